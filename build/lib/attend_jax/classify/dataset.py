"""Labelled user-state dataset with the paper's class counts (Table I), drawn from time sequences.

The paper's dataset (48,087 detections of eight lab members: 9,618 standing, 7,409 sitting, 12,198
walking, 18,862 talking) is not public.  This module builds a synthetic stand-in: short scripted
*episodes* of one user and up to four other people, integrated at ``dt = 0.1`` s and passed through the
project's perception model (:func:`attend_jax.sensing.perception.detect`, vmapped over episodes, scanned over
time).  The label of every frame is the scripted ground-truth state.  Episode types:

- ``stand``: walk in, stop (linear deceleration over ``ramp_s``), stand ``U(stand_min_s, stand_max_s)``
  with postural sway and a drifting body yaw, walk on in a new direction;
- ``sit``: walk in, stop, turn to the chair's facing over ``sit_turn_s`` (labelled STANDING: the user has
  stopped), sit down over ``sit_down_s`` with a cosine height profile (labelled SITTING once a fraction
  ``sit_label_frac`` of the descent is done), stay seated (posture sway of the reported height), stand up
  the same way (SITTING until ``1 - sit_label_frac`` of the rise), walk on;
- ``talk``: a partner (and with ``group3_prob`` a second one) stands at the talk spot; the user walks in
  and stops ``U(talk_dist_min_m, talk_dist_max_m)`` from the partner; both face a common point to one side
  of the line between them (an F-formation: each body yaw is the bearing to the partner turned by a half
  angle ``U(0, talk_converge_deg)``), plus a slowly drifting true yaw jitter; walk on.
- Every episode has two bystander slots, each occupied with ``bystander_prob``: a person standing
  ``U(bystander_min_m, bystander_max_m)`` from the user's stop with a random, drifting yaw (the source of
  the paper's stand -> talk confusions when two rays happen to cross).

Walking frames are the walk-in/walk-out segments (deceleration and start-up ramps included: the paper's
"walking people slowing down").  Class counts are exact by construction: dwell lengths are drawn until
each class reaches its count, the last one is trimmed, and the walking count is split over the walk
segments.  The plan (episode types and lengths) depends only on the seed; the knobs change motion and
noise only, so calibration compares like with like.

The detector noise of this dataset (:class:`DatasetKnobs` ``pos_std``, ``vel_alpha`` ...) is the
dataset's own, calibrated against Table I; it is *not* the SPEC perception default (see
docs/CLASSIFIER.md for why the SPEC default cannot reproduce Table I).  The calibration itself, the
cascade's accuracy and the evaluation report are in :mod:`attend_jax.classify.report`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from scipy.signal import lfilter

from attend_jax.classify import cascade_np as classify_np
from attend_jax.sensing.perception import PerceptionParams, detect, init_tracks
from attend_jax.user_state import UserState

W, S, T_, K_ = int(UserState.WALKING), int(UserState.STANDING), int(UserState.SITTING), int(UserState.TALKING)
#: the paper's per-class counts (Table I)
PAPER_COUNTS: dict[int, int] = {S: 9618, T_: 7409, W: 12198, K_: 18862}
#: the paper's per-class accuracy in percent (Table I) and the total
PAPER_ACCURACY: dict[str, float] = {"standing": 86.5, "sitting": 96.7, "walking": 94.7, "talking": 76.2, "total": 86.1}
N_OTHERS = 4  # static: slots 0-1 talk partners, 2-3 bystanders


@dataclass(frozen=True)
class DatasetKnobs:
    """Every modelling choice of the generator, with its unit.  Defaults = the calibrated values."""

    dt: float = 0.1  # s, frame period
    # detector of the lab dataset (calibrated; the SPEC perception defaults are 0.05 / 0.5 / 0.04 / 15)
    pos_std: float = 0.010  # m, per-axis position noise per frame
    vel_alpha: float = 0.3  # smoothing factor of the finite-difference velocity
    height_std: float = 0.04  # m, per-frame height noise
    yaw_std_deg: float = 15.0  # deg, body-orientation noise per frame
    # walking
    walk_speed_mean: float = 1.0  # m/s (SPEC target speed)
    walk_speed_std: float = 0.15  # m/s
    walk_speed_min: float = 0.6  # m/s
    walk_speed_max: float = 1.5  # m/s
    ramp_s: float = 0.8  # s, linear speed ramp when stopping and starting
    walk_yaw_sway_deg: float = 3.0  # deg, body-yaw wobble while walking
    walk_min_s: float = 1.0  # s, shortest walk segment
    # standing
    height_mean: float = 1.65  # m (SPEC)
    height_std_person: float = 0.07  # m (SPEC)
    sway_std_m: float = 0.01  # m, postural sway of a standing person (AR(1) position offset)
    sway_tau_s: float = 1.0  # s, sway correlation time
    stand_yaw_drift_deg: float = 20.0  # deg, std of a stander's slowly drifting body yaw
    yaw_drift_tau_s: float = 4.0  # s
    # sitting
    seated_height_mean: float = 0.80  # m, detector height of a seated person (SPEC, total spread below)
    seated_height_std: float = 0.08  # m, SPEC total std; split into per-person and posture parts
    seated_posture_std: float = 0.04  # m, slow posture variation within a sitting (AR(1), tau below)
    seated_posture_tau_s: float = 3.0  # s
    seated_sway_m: float = 0.003  # m, position sway while seated
    sit_turn_s: float = 1.5  # s (SPEC scenario sit_turn_s)
    sit_down_s: float = 1.0  # s (SPEC scenario sit_down_s)
    sit_label_frac: float = 0.6  # fraction of the descent after which the frame is labelled SITTING
    # talking
    talk_dist_min_m: float = 0.8  # m (SPEC)
    talk_dist_max_m: float = 1.5  # m (SPEC)
    talk_converge_deg: float = 35.0  # deg, max half angle of the F-formation (0 = exactly head-on)
    talk_yaw_jitter_deg: float = 8.0  # deg, std of the true yaw jitter while talking (AR(1))
    talk_yaw_tau_s: float = 2.0  # s
    group3_prob: float = 0.25  # probability of a second partner (group of three)
    # bystanders
    bystander_prob: float = 0.2  # probability each of the two bystander slots is occupied
    bystander_min_m: float = 0.8  # m
    bystander_max_m: float = 2.5  # m
    # dwell durations (SPEC scenario)
    stand_min_s: float = 5.0
    stand_max_s: float = 20.0
    sit_min_s: float = 10.0
    sit_max_s: float = 30.0
    talk_min_s: float = 10.0
    talk_max_s: float = 30.0

    def perception(self) -> PerceptionParams:
        return PerceptionParams(
            enabled=1.0,
            pos_std=self.pos_std,
            vel_alpha=self.vel_alpha,
            height_std=self.height_std,
            yaw_std=math.radians(self.yaw_std_deg),
        )


#: held-out variant: a different (worse) detector, used with a different seed
HELDOUT_KNOBS = dataclasses.replace(DatasetKnobs(), pos_std=0.012, yaw_std_deg=20.0, height_std=0.05)


@struct.dataclass
class Sequences:
    """Ground truth of E padded episodes of length <= T (numpy arrays; ``mask`` marks real frames)."""

    label: np.ndarray  # (E, T) int32 UserState
    mask: np.ndarray  # (E, T) bool
    pos: np.ndarray  # (E, T, 1 + N_OTHERS, 2) m, slot 0 = user
    yaw: np.ndarray  # (E, T, 1 + N_OTHERS) rad
    height: np.ndarray  # (E, T, 1 + N_OTHERS) m
    present: np.ndarray  # (E, T, 1 + N_OTHERS) bool


@struct.dataclass
class Dataset:
    """Detections of the user and the others plus the cascade's evidence, per frame."""

    label: np.ndarray  # (E, T) int32
    mask: np.ndarray  # (E, T) bool
    user_pos: np.ndarray  # (E, T, 2) m
    user_vel: np.ndarray  # (E, T, 2) m/s
    user_height: np.ndarray  # (E, T) m
    user_yaw: np.ndarray  # (E, T) rad
    others_pos: np.ndarray  # (E, T, K, 2) m
    others_yaw: np.ndarray  # (E, T, K) rad
    others_valid: np.ndarray  # (E, T, K) bool
    evidence: np.ndarray  # (E, T, 3) bool, classify_np.cascade_evidence

    def counts(self) -> dict[int, int]:
        return {s: int(np.sum((self.label == s) & self.mask)) for s in range(4)}


# ---------------------------------------------------------------------------------------------------------
# planning (depends on the seed only)
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Plan:
    kind: str  # "stand" | "sit" | "talk"
    dwell: int  # frames labelled with the dwell state (sitting: the SITTING-labelled frames)
    walk_in: int  # frames
    walk_out: int  # frames


def _draw_dwells(rng: np.random.Generator, target: int, lo_s: float, hi_s: float, dt: float) -> list[int]:
    """Durations (frames) drawn U(lo, hi) until they sum to ``target``; the last one is trimmed/merged."""
    lo, hi = int(round(lo_s / dt)), int(round(hi_s / dt))
    out: list[int] = []
    while sum(out) < target:
        out.append(int(rng.integers(lo, hi + 1)))
    out[-1] -= sum(out) - target
    if out[-1] < lo // 2 and len(out) > 1:
        last = out.pop()
        out[-1] += last
    return out


def _sit_frames(k: DatasetKnobs) -> tuple[int, int, int]:
    """(turn frames, descent frames, descent frames labelled SITTING)."""
    n_turn = int(round(k.sit_turn_s / k.dt))
    n_down = int(round(k.sit_down_s / k.dt))
    tau = (np.arange(n_down) + 1.0) / n_down
    return n_turn, n_down, int(np.sum(tau >= k.sit_label_frac))


def plan_episodes(seed: int, k: DatasetKnobs, counts: dict[int, int] = PAPER_COUNTS) -> list[_Plan]:
    """Episode list whose labels sum exactly to ``counts``."""
    rng = np.random.default_rng(seed)
    n_turn, n_down, n_down_sit = _sit_frames(k)
    stand_in_sit = n_turn + 2 * (n_down - n_down_sit)  # STANDING frames inside a sit episode
    # sitting: labelled frames = hold + 2 * n_down_sit
    sit_holds = _draw_dwells(rng, counts[T_], k.sit_min_s, k.sit_max_s, k.dt)
    plans: list[tuple[str, int]] = [("sit", d) for d in sit_holds]
    n_stand = counts[S] - stand_in_sit * len(sit_holds)
    plans += [("stand", d) for d in _draw_dwells(rng, n_stand, k.stand_min_s, k.stand_max_s, k.dt)]
    plans += [("talk", d) for d in _draw_dwells(rng, counts[K_], k.talk_min_s, k.talk_max_s, k.dt)]
    order = rng.permutation(len(plans))
    plans = [plans[i] for i in order]
    # walking: split the count over 2 segments per episode with random shares, each >= walk_min
    n_seg = 2 * len(plans)
    w_min = int(round(k.walk_min_s / k.dt))
    spare = counts[W] - n_seg * w_min
    if spare < 0:
        raise ValueError("walking count too small for the walk segments")
    share = rng.dirichlet(np.full(n_seg, 2.0)) * spare
    seg = np.floor(share).astype(int)
    seg[np.argsort(share - seg)[::-1][: spare - seg.sum()]] += 1
    seg += w_min
    return [_Plan(kind, d, int(seg[2 * i]), int(seg[2 * i + 1])) for i, (kind, d) in enumerate(plans)]


# ---------------------------------------------------------------------------------------------------------
# kinematics (numpy; one episode at a time, vectorised over its frames)
# ---------------------------------------------------------------------------------------------------------


def _ar1(rng: np.random.Generator, n: int, std: float, tau_s: float, dt: float, shape: tuple[int, ...] = ()) -> np.ndarray:
    """Stationary AR(1) noise (n, *shape) with marginal std ``std`` and correlation time ``tau_s``."""
    a = math.exp(-dt / tau_s)
    xi = rng.standard_normal((n,) + shape)
    xi[0] = xi[0] / math.sqrt(1.0 - a * a)  # start in the stationary distribution
    return std * lfilter([math.sqrt(1.0 - a * a)], [1.0, -a], xi, axis=0)


def _unit(a: np.ndarray | float) -> np.ndarray:
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _walk(rng: np.random.Generator, n: int, v: float, ramp: int, stop_at_end: bool, dt: float) -> np.ndarray:
    """Speed profile (n,) m/s of a walk segment that ends in a stop or starts from rest."""
    i = np.arange(n, dtype=float)
    frac = (n - i) / ramp if stop_at_end else (i + 1.0) / ramp
    return v * np.clip(frac, 0.0, 1.0) * (1.0 + 0.03 * rng.standard_normal(n))


def _episode(rng: np.random.Generator, plan: _Plan, k: DatasetKnobs) -> dict[str, np.ndarray]:
    dt = k.dt
    ramp = max(1, int(round(k.ramp_s / dt)))
    d2r = math.pi / 180.0
    v = float(np.clip(rng.normal(k.walk_speed_mean, k.walk_speed_std), k.walk_speed_min, k.walk_speed_max))
    h_stand = rng.normal(k.height_mean, k.height_std_person)
    heading_in = rng.uniform(-math.pi, math.pi)
    stop = np.zeros(2)
    n_turn, n_down, n_down_sit = _sit_frames(k)

    # ---- dwell part: per-frame user pos offset, yaw, height, labels
    if plan.kind == "stand":
        n_d = plan.dwell
        lab_d = np.full(n_d, S)
        off = _ar1(rng, n_d, k.sway_std_m, k.sway_tau_s, dt, (2,))
        yaw_d = heading_in + _ar1(rng, n_d, k.stand_yaw_drift_deg * d2r, k.yaw_drift_tau_s, dt)
        h_d = np.full(n_d, h_stand)
        heading_out = heading_in + rng.uniform(-math.pi / 2, math.pi / 2)
    elif plan.kind == "sit":
        hold = plan.dwell - 2 * n_down_sit
        face = heading_in + rng.uniform(-math.pi, math.pi)
        tau = (np.arange(n_down) + 1.0) / n_down
        prof = (1.0 - np.cos(math.pi * tau)) / 2.0  # 0 -> 1 cosine descent
        std_person = math.sqrt(max(k.seated_height_std**2 - k.seated_posture_std**2 - k.height_std**2, 0.0))
        h_sit_mean = rng.normal(k.seated_height_mean, std_person)
        posture = _ar1(rng, hold, k.seated_posture_std, k.seated_posture_tau_s, dt)
        h_down = h_stand - (h_stand - h_sit_mean) * prof
        h_d = np.concatenate([np.full(n_turn, h_stand), h_down, h_sit_mean + posture, h_down[::-1]])
        turn = (np.arange(n_turn) + 1.0) / n_turn
        dyaw = math.remainder(face - heading_in, 2 * math.pi)
        yaw_turn = heading_in + dyaw * (1.0 - np.cos(math.pi * turn)) / 2.0
        n_d = n_turn + 2 * n_down + hold
        yaw_d = np.concatenate([yaw_turn, np.full(n_d - n_turn, face)])
        yaw_d = yaw_d + _ar1(rng, n_d, 2.0 * d2r, k.yaw_drift_tau_s, dt)
        sit_desc = tau >= k.sit_label_frac
        lab_d = np.concatenate(
            [np.full(n_turn, S), np.where(sit_desc, T_, S), np.full(hold, T_), np.where(sit_desc[::-1], T_, S)]
        )
        off = np.concatenate(
            [_ar1(rng, n_turn, k.sway_std_m, k.sway_tau_s, dt, (2,)),
             _ar1(rng, n_d - n_turn, k.seated_sway_m, k.sway_tau_s, dt, (2,))]
        )
        heading_out = face + rng.uniform(-math.pi / 2, math.pi / 2)
    else:  # talk
        n_d = plan.dwell
        lab_d = np.full(n_d, K_)
        off = _ar1(rng, n_d, k.sway_std_m, k.sway_tau_s, dt, (2,))
        h_d = np.full(n_d, h_stand)
        heading_out = 0.0  # set below, away from the partner

    # ---- others: slots 0,1 partners, 2,3 bystanders (fixed spots near the stop)
    n_in, n_out = plan.walk_in, plan.walk_out
    n = n_in + n_d + n_out
    o_pos = np.zeros((n, N_OTHERS, 2))
    o_yaw = np.zeros((n, N_OTHERS))
    o_h = np.tile(rng.normal(k.height_mean, k.height_std_person, N_OTHERS), (n, 1))
    present = np.zeros((n, N_OTHERS), bool)
    # random draws are consumed whether or not a slot is occupied, so changing a probability knob does
    # not reshuffle the rest of the episode (calibration compares like with like)
    for j in (2, 3):
        occupied = rng.random() < k.bystander_prob
        r = rng.uniform(k.bystander_min_m, k.bystander_max_m)
        b = rng.uniform(-math.pi, math.pi)
        o_pos[:, j] = stop + r * _unit(b) + _ar1(rng, n, k.sway_std_m, k.sway_tau_s, dt, (2,))
        o_yaw[:, j] = rng.uniform(-math.pi, math.pi) + _ar1(
            rng, n, k.stand_yaw_drift_deg * d2r, k.yaw_drift_tau_s, dt
        )
        present[:, j] = occupied
    if plan.kind == "talk":
        dist = rng.uniform(k.talk_dist_min_m, k.talk_dist_max_m)
        bearing = heading_in + rng.normal(0.0, 0.2)  # the partner is roughly ahead of the arriving user
        q = stop + dist * _unit(bearing)
        beta = rng.uniform(0.0, k.talk_converge_deg * d2r) * rng.choice([-1.0, 1.0])
        user_face = bearing + beta  # the user faces a point to one side of the line ...
        partner_face = bearing + math.pi - beta  # ... and so does the partner: the rays cross between them
        jit = k.talk_yaw_jitter_deg * d2r
        yaw_d = user_face + _ar1(rng, n_d, jit, k.talk_yaw_tau_s, dt)
        o_pos[:, 0] = q + _ar1(rng, n, k.sway_std_m, k.sway_tau_s, dt, (2,))
        o_yaw[:, 0] = partner_face + _ar1(rng, n, jit, k.talk_yaw_tau_s, dt)
        present[:, 0] = True
        group3 = rng.random() < k.group3_prob
        # third member on the far side of the point where the two rays cross, facing it
        mid = 0.5 * (stop + q)
        centre = stop + 0.5 * dist / math.cos(beta) * _unit(user_face)
        side = np.sign(beta) if beta != 0.0 else 1.0
        p3 = mid + side * (np.linalg.norm(centre - mid) + rng.uniform(0.6, 1.0)) * _unit(bearing + math.pi / 2)
        o_pos[:, 1] = p3 + _ar1(rng, n, k.sway_std_m, k.sway_tau_s, dt, (2,))
        o_yaw[:, 1] = math.atan2(*(centre - p3)[::-1]) + _ar1(rng, n, jit, k.talk_yaw_tau_s, dt)
        present[:, 1] = group3
        heading_out = bearing + math.pi + rng.uniform(-math.pi / 3, math.pi / 3)

    # ---- walk segments
    v_in = _walk(rng, n_in, v, ramp, True, dt)
    v_out = _walk(rng, n_out, v, ramp, False, dt)
    s_in = np.cumsum(v_in[::-1])[::-1] * dt - v_in * dt  # distance still to go at the end of each frame
    p_in = stop - s_in[:, None] * _unit(heading_in)
    p_out = stop + off[-1] + (np.cumsum(v_out) * dt)[:, None] * _unit(heading_out)
    yaw_in = heading_in + _ar1(rng, n_in, k.walk_yaw_sway_deg * d2r, 1.0, dt)
    yaw_out = heading_out + _ar1(rng, n_out, k.walk_yaw_sway_deg * d2r, 1.0, dt)
    pos = np.concatenate([p_in, stop + off, p_out])
    yaw = np.concatenate([yaw_in, yaw_d, yaw_out])
    height = np.concatenate([np.full(n_in, h_stand), h_d, np.full(n_out, h_stand)])
    label = np.concatenate([np.full(n_in, W), lab_d, np.full(n_out, W)]).astype(np.int32)
    return {
        "label": label,
        "pos": np.concatenate([pos[:, None], o_pos], axis=1),
        "yaw": np.concatenate([yaw[:, None], o_yaw], axis=1),
        "height": np.concatenate([height[:, None], o_h], axis=1),
        "present": np.concatenate([np.ones((n, 1), bool), present], axis=1),
    }


def make_sequences(seed: int, knobs: DatasetKnobs = DatasetKnobs(), counts: dict[int, int] = PAPER_COUNTS) -> Sequences:
    """Ground-truth episodes, padded to a multiple of 64 frames."""
    plans = plan_episodes(seed, knobs, counts)
    # one generator per episode: an episode's draws do not depend on the knobs' effect on other episodes
    eps = [_episode(np.random.default_rng([seed, 1, i]), p, knobs) for i, p in enumerate(plans)]
    t_max = int(math.ceil(max(len(e["label"]) for e in eps) / 64.0) * 64)
    e_n, p_n = len(eps), 1 + N_OTHERS

    def pad(name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
        out = np.zeros((e_n, t_max) + shape, dtype)
        for i, e in enumerate(eps):
            out[i, : len(e["label"])] = e[name]
        return out

    mask = np.zeros((e_n, t_max), bool)
    for i, e in enumerate(eps):
        mask[i, : len(e["label"])] = True
    return Sequences(
        label=pad("label", (), np.int32),
        mask=mask,
        pos=pad("pos", (p_n, 2), np.float32),
        yaw=pad("yaw", (p_n,), np.float32),
        height=pad("height", (p_n,), np.float32),
        present=pad("present", (p_n,), bool) & mask[..., None],
    )


@jax.jit
def _perceive(key: jax.Array, pos: jax.Array, yaw: jax.Array, height: jax.Array, present: jax.Array,
              params: PerceptionParams, dt: jax.Array):
    """Detector over (E, T, P) ground truth: vmap over episodes, scan over time."""

    def one(key_e, pos_e, yaw_e, h_e, pres_e):
        def step(tracks, xs):
            k, p, y, h, v = xs
            det, tracks = detect(k, p, y, h, v, tracks, params, dt)
            return tracks, det

        keys = jax.random.split(key_e, pos_e.shape[0])
        _, dets = jax.lax.scan(step, init_tracks(pos_e.shape[1]), (keys, pos_e, yaw_e, h_e, pres_e))
        return dets

    return jax.vmap(one)(jax.random.split(key, pos.shape[0]), pos, yaw, height, present)


def perceive(seq: Sequences, knobs: DatasetKnobs, seed: int) -> Dataset:
    """Run the perception model over the sequences and evaluate the cascade's evidence."""
    dets = _perceive(
        jax.random.PRNGKey(seed), jnp.asarray(seq.pos), jnp.asarray(seq.yaw), jnp.asarray(seq.height),
        jnp.asarray(seq.present), knobs.perception(), jnp.float32(knobs.dt),
    )
    d = jax.tree_util.tree_map(np.asarray, dets)
    ev = classify_np.cascade_evidence(
        d.pos[:, :, 0], d.vel[:, :, 0], d.height[:, :, 0], d.yaw[:, :, 0],
        d.pos[:, :, 1:], d.yaw[:, :, 1:], d.valid[:, :, 1:],
    )
    return Dataset(
        label=seq.label, mask=seq.mask, user_pos=d.pos[:, :, 0], user_vel=d.vel[:, :, 0],
        user_height=d.height[:, :, 0], user_yaw=d.yaw[:, :, 0], others_pos=d.pos[:, :, 1:],
        others_yaw=d.yaw[:, :, 1:], others_valid=d.valid[:, :, 1:], evidence=ev & seq.mask[..., None],
    )


def make_dataset(seed: int = 0, knobs: DatasetKnobs = DatasetKnobs(), counts: dict[int, int] = PAPER_COUNTS) -> Dataset:
    """The labelled dataset: exact ``counts`` per class, in time sequences (episodes)."""
    return perceive(make_sequences(seed, knobs, counts), knobs, seed)
