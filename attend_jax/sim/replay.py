"""Replayed real crowds: the other people follow recorded ETH/UCY tracks (docs/MODEL.md "Evaluation protocol").

A scene folder in obsmat format (``obsmat.txt``, read by :mod:`attend_jax.data.ethucy`) gives per pedestrian
the runs of positions 0.4 s apart.  ETH/UCY coordinates are used as metres in the world frame.

**Resampling.**  A run with sample times t_0 < ... < t_n [s] exists at the control times k * dt with
t_0 <= k dt <= t_n; there its position is the linear interpolation of its samples, its velocity the slope of
the segment it lies on (the last segment's at t_n) and its orientation the heading of that velocity (held
while slower than ``yaw_min_speed_mps``).  A pedestrian appears at its first sample and leaves after its last;
a missing frame splits its run (it leaves and comes back).  Nobody reacts to anyone: replayed people are not
pushed by the social force, the robot or the target.

**Lanes.**  The runs are packed into ``L`` lanes, each a sequence of runs that do not overlap in time and are
at least ``lane_gap_steps`` empty steps apart (so the detector drops one person's track before the next
appears in that lane); greedy by start time, which needs the fewest lanes (the most people present at once,
when the gap is 0).  The result is a padded array: positions ``(T, L, 2)`` with an active mask ``(T, L)``.
Lane ``l`` is people slot ``first_slot + l`` (slot 0 is the target; in ``talk`` / ``combined`` slot 1 is
its talk partner), so replayed people are people like any others for the LIDAR, the detector, the maps, the
collision test and the target's social force.  The slots are static (``env.max_people``): a scene needs
``first_slot + L`` of them, and :func:`attach` raises an error naming the value to set when there are fewer
(the protocol raises ``env.max_people`` to that value unless it is set explicitly); no one is dropped.

**Time.**  Case ``i`` draws its start index from its reset key: ``start_candidates`` uniform draws from
``0 .. n_starts - 1``, of which the first with every present replayed person at least ``start_clear_m`` from
the robot's and the target's start is taken (the last one when none is).  ``n_starts = T - episode steps``
(at least 1), so the recording covers the episode when it is long enough; beyond its end everybody leaves.
Each env step advances the tracks by one dt.

**Open world.**  Without a world file the world is the scene's bounding box grown by ``margin_m``, walled at
its border, with ``n_routes`` target routes through the busiest area (the cell of the highest density of
recorded positions, smoothed over ``busy_window_m``): straight lines at ``180 / n_routes`` deg steps from the
main walking direction (the principal axis of the recorded velocities), across the bounding box, via the
busiest point when both legs are at least ``min_leg_m`` long; each is walked either way.
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from attend_jax.data import ethucy
from attend_jax.sim.people import MODE_REPLAY, PARK
from attend_jax.sim.types import PeopleState
from attend_jax.sim.world import ROUTE_CLEARANCE, World, WorldError
from attend_jax.sim.world_checks import parse_world


class ReplayError(WorldError):
    """A replayed scene is malformed or does not fit the env.  The message is one line naming the scene."""


@dataclass(frozen=True)
class ReplayConfig:
    """Modelling choices of a crowd replay (hashed into the protocol's case-list version)."""

    margin_m: float = 1.0  # m, the open world's walls lie this far outside the scene's bounding box
    n_routes: int = 4  # target routes of the open world, 180 / n_routes deg apart (each walked either way)
    density_cell_m: float = 0.5  # m, cell of the density grid of recorded positions
    busy_window_m: float = 2.0  # m, side of the square the density is summed over (the busiest area)
    min_leg_m: float = 4.0  # m, shortest leg of an open-world route (the robot starts 1 m behind the target)
    yaw_min_speed_mps: float = 0.2  # m/s, below this a replayed person keeps its last orientation
    lane_gap_steps: int = 1  # steps a lane stays empty between two people
    start_candidates: int = 16  # static: start times drawn per case (the first clear one is taken)
    start_clear_m: float = 1.0  # m, a start time keeps every present person this far from the robot and target


@struct.dataclass
class ReplayArrays:
    """The lanes at the control times, part of the traced params (``PhysicsParams.replay``)."""

    pos: jax.Array  # (T, L, 2) float32 [m] (0 where the lane is empty)
    vel: jax.Array  # (T, L, 2) float32 [m/s]
    yaw: jax.Array  # (T, L) float32 [rad]
    active: jax.Array  # (T, L) bool, the lane holds a person at step k
    n_starts: jax.Array  # () int32, a case starts at one of the steps 0 .. n_starts - 1
    start_clear_m: jax.Array  # () float32 [m]


@dataclass(frozen=True)
class Lanes:
    """Host (numpy) form of :class:`ReplayArrays` for one dt."""

    pos: np.ndarray  # (T, L, 2) float64 [m]
    vel: np.ndarray  # (T, L, 2) float64 [m/s]
    yaw: np.ndarray  # (T, L) float64 [rad]
    active: np.ndarray  # (T, L) bool


def first_slot(scenario: str) -> int:
    """People slot of lane 0: after the target (slot 0) and, in ``talk`` / ``combined``, its partner (slot 1)."""
    return 2 if scenario in ("talk", "combined") else 1


def resample(t: np.ndarray, xy: np.ndarray, dt: float, yaw_min_speed: float = 0.2
             ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """One run (times (n,) [s], positions (n, 2) [m]) at the control times k dt inside [t_0, t_n]: (first k,
    positions (m, 2), velocities (m, 2), yaws (m,)); m = 0 when no control time falls inside."""
    k0, k1 = math.ceil(t[0] / dt - 1e-6), math.floor(t[-1] / dt + 1e-6)
    tk = np.arange(k0, k1 + 1) * dt
    pos = np.stack([np.interp(tk, t, xy[:, 0]), np.interp(tk, t, xy[:, 1])], -1)
    if len(t) < 2:
        return k0, pos, np.zeros_like(pos), np.zeros(len(tk))
    seg = np.clip(np.searchsorted(t, tk + 1e-9, side="right") - 1, 0, len(t) - 2)
    vel = (xy[seg + 1] - xy[seg]) / (t[seg + 1] - t[seg])[:, None]
    moving = np.linalg.norm(vel, axis=-1) > yaw_min_speed
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    yaw = np.zeros(len(tk))
    if moving.any():  # hold the last heading while slow (the first one before the person first moves)
        last = np.maximum.accumulate(np.where(moving, np.arange(len(tk)), -1))
        yaw = heading[np.where(last >= 0, last, np.argmax(moving))]
    return k0, pos, vel, yaw


@dataclass(frozen=True, eq=False)
class Crowd:
    """A recorded scene ready to replay (host side); :func:`load_crowd` builds it."""

    name: str  # the scene folder's name
    path: Path  # the scene folder
    runs: tuple  # ((t (n,) [s], positions (n, 2) [m]), ...) every contiguous run of every pedestrian
    duration_s: float  # s, first to last annotated frame
    rc: ReplayConfig

    @property
    def obsmat(self) -> Path:
        return self.path / "obsmat.txt"

    @property
    def tag(self) -> str:
        """The case-list tag of the replay, ``replay-<scene>``."""
        return f"replay-{self.name}"

    def fingerprint(self) -> bytes:
        """What the case list hashes besides the world: the recording's bytes and the replay settings."""
        return self.obsmat.read_bytes() + json.dumps(dataclasses.asdict(self.rc), sort_keys=True).encode()

    def lanes(self, dt: float) -> Lanes:
        """The runs resampled to ``dt`` [s] and packed into lanes (module docstring)."""
        n_t = int(math.floor(self.duration_s / dt + 1e-6)) + 1
        pieces = [resample(t, p, dt, self.rc.yaw_min_speed_mps) for t, p in self.runs]
        pieces = sorted((pc for pc in pieces if len(pc[1])), key=lambda pc: pc[0])
        free: list[tuple[int, int]] = []  # (first step the lane is free again, lane)
        lane_of, n_l = [], 0
        for k0, pos, _, _ in pieces:
            if free and free[0][0] <= k0:
                lane = heapq.heappop(free)[1]
            else:
                lane, n_l = n_l, n_l + 1
            lane_of.append(lane)
            heapq.heappush(free, (k0 + len(pos) + self.rc.lane_gap_steps, lane))
        out = Lanes(np.zeros((n_t, n_l, 2)), np.zeros((n_t, n_l, 2)), np.zeros((n_t, n_l)),
                    np.zeros((n_t, n_l), bool))
        for (k0, pos, vel, yaw), lane in zip(pieces, lane_of, strict=True):
            sl = slice(k0, k0 + len(pos))
            out.pos[sl, lane], out.vel[sl, lane], out.yaw[sl, lane], out.active[sl, lane] = pos, vel, yaw, True
        return out

    def slots_needed(self, dt: float, scenario: str) -> int:
        """``env.max_people`` this scene needs: the target (and partner) plus one slot per lane."""
        return first_slot(scenario) + self.lanes(dt).active.shape[1]

    @cached_property
    def world(self) -> World:
        """The open world of the scene (module docstring), validated by the world loader."""
        return open_world(self)


def load_crowd(scene_dir: str | Path, rc: ReplayConfig = ReplayConfig()) -> Crowd:
    """Read a scene folder (``obsmat.txt``).  Missing file: FileNotFoundError; bad content or settings:
    :class:`ReplayError` (one line)."""
    path = Path(scene_dir)
    if rc.margin_m < ROUTE_CLEARANCE + 0.05:
        raise ReplayError(f"{path}: replay margin_m must be >= {ROUTE_CLEARANCE + 0.05} m (routes keep "
                          f"{ROUTE_CLEARANCE} m from walls), got {rc.margin_m}")
    try:
        runs, duration = ethucy.load_timed_tracks(path)
    except ethucy.ObsmatError as e:
        raise ReplayError(str(e)) from None
    return Crowd(name=path.resolve().name, path=path, runs=tuple(runs), duration_s=duration, rc=rc)


def open_world(crowd: Crowd) -> World:
    """The scene's bounding box plus ``margin_m``, walled, with routes through its busiest area."""
    rc = crowd.rc
    xy = np.concatenate([p for _, p in crowd.runs])
    lo, hi = xy.min(0), xy.max(0)
    cell = rc.density_cell_m
    shape = np.maximum(np.ceil((hi - lo) / cell).astype(int), 1)
    idx = np.minimum(((xy - lo) / cell).astype(int), shape - 1)
    grid = np.zeros(shape)
    np.add.at(grid, (idx[:, 0], idx[:, 1]), 1.0)
    w = max(1, int(round(rc.busy_window_m / cell)))
    c = np.pad(grid, ((w, 0), (w, 0))).cumsum(0).cumsum(1)  # window sums ending at each cell (summed area)
    busy = c[w:, w:] - c[:-w, w:] - c[w:, :-w] + c[:-w, :-w]
    i, j = np.unravel_index(np.argmax(busy), busy.shape)
    centre = lo + (np.array([i, j]) + 1.0 - 0.5 * w) * cell  # the window's centre
    centre = np.clip(centre, lo + 1e-3, hi - 1e-3)
    vel = np.concatenate([np.diff(p, axis=0) / np.diff(t)[:, None] for t, p in crowd.runs if len(t) > 1])
    cov = vel.T @ vel
    main_dir = 0.5 * math.atan2(2.0 * cov[0, 1], cov[0, 0] - cov[1, 1])  # principal axis of the velocities
    routes = {}
    for k in range(rc.n_routes):
        ang = main_dir + k * math.pi / rc.n_routes
        u = np.array([math.cos(ang), math.sin(ang)])
        s_lo, s_hi = -np.inf, np.inf  # the line centre + s u inside the bounding box
        for d in range(2):
            if abs(u[d]) > 1e-9:
                a, b = sorted(((lo[d] - centre[d]) / u[d], (hi[d] - centre[d]) / u[d]))
                s_lo, s_hi = max(s_lo, a), min(s_hi, b)
        if s_hi - s_lo < rc.min_leg_m:
            continue
        ends = [centre + s_lo * u, centre + s_hi * u]
        pts = [ends[0], centre, ends[1]] if min(-s_lo, s_hi) >= rc.min_leg_m else ends
        routes[f"r{round(math.degrees(ang)) % 360:03d}"] = [[round(float(v), 4) for v in q] for q in pts]
    if not routes:
        raise ReplayError(f"{crowd.path}: the scene's bounding box {np.round(hi - lo, 2).tolist()} m is too "
                          f"small for a {rc.min_leg_m} m route")
    m, half = rc.margin_m, 0.5 * rc.busy_window_m
    b = [float(lo[0] - m), float(lo[1] - m), float(hi[0] + m), float(hi[1] + m)]
    area = [*np.maximum(centre - half, lo).tolist(), *np.minimum(centre + half, hi).tolist()]
    data = {"name": f"{crowd.name}-open", "bounds": b,
            "walls": [{"polyline": [[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]], "closed": True}],
            "routes": routes, "crowd_areas": [area], "designated_route": next(iter(routes))}
    return parse_world(data, f"{crowd.obsmat} (open world)")


def attach(crowd: Crowd, cfg: Any, static: Any, params: Any, world: World) -> tuple[Any, Any]:
    """The env's ``EnvStatic`` and ``EnvParams`` with the crowd replayed (``replay_lanes`` and
    ``PhysicsParams.replay`` set).  Raises :class:`ReplayError` when the slots are too few or a recorded
    position lies outside ``world``'s bounds."""
    from attend_jax.sim.params import DEFAULT_TIME_LIMIT_S

    dt = float(cfg.env.dt)
    lanes = crowd.lanes(dt)
    need = first_slot(cfg.env.user_state) + lanes.active.shape[1]
    if cfg.env.max_people < need:
        raise ReplayError(f"{crowd.path}: the replay needs env.max_people >= {need} ({lanes.active.shape[1]} "
                          f"lanes of replayed people + the target), got {cfg.env.max_people}; "
                          f"set env.max_people={need}")
    xy = lanes.pos[lanes.active]
    bx = world.bounds
    out = (xy[:, 0] < bx[0]) | (xy[:, 0] > bx[2]) | (xy[:, 1] < bx[1]) | (xy[:, 1] > bx[3])
    if out.any():
        raise ReplayError(f"{crowd.path}: {out.mean():.0%} of the replayed positions lie outside the bounds "
                          f"{list(bx)} of world {world.name!r}; give a world drawn for this scene or none")
    limit = cfg.env.time_limit_s or DEFAULT_TIME_LIMIT_S[cfg.env.user_state]
    n_starts = max(lanes.active.shape[0] - int(math.ceil(limit / dt - 1e-6)), 1)
    f32 = jnp.float32
    arrays = ReplayArrays(pos=jnp.asarray(lanes.pos, f32), vel=jnp.asarray(lanes.vel, f32),
                          yaw=jnp.asarray(lanes.yaw, f32), active=jnp.asarray(lanes.active),
                          n_starts=jnp.int32(n_starts), start_clear_m=f32(crowd.rc.start_clear_m))
    static = dataclasses.replace(static, replay_lanes=lanes.active.shape[1],
                                 replay_start_candidates=crowd.rc.start_candidates)
    return static, params.replace(physics=params.physics.replace(replay=arrays))


# -- JAX side (one env) ----------------------------------------------------------------------------------


def place(ppl: PeopleState, rp: ReplayArrays, t: jax.Array, static: Any) -> PeopleState:
    """People with the replayed slots at replay step ``t`` (() int32): lane ``l`` in slot ``first_slot + l``;
    empty lanes, steps past the recording's end and the slots after the last lane are inactive and parked."""
    n_t, n_l = rp.active.shape
    slot = jnp.arange(static.max_people)
    lane = slot - first_slot(static.scenario)
    mine, is_lane = lane >= 0, (lane >= 0) & (lane < n_l)
    li = jnp.clip(lane, 0, n_l - 1)
    k = jnp.clip(t, 0, n_t - 1)
    act = is_lane & rp.active[k, li] & (t < n_t)
    park = PARK + 3.0 * slot[:, None].astype(jnp.float32)
    m2 = mine[:, None]
    return ppl.replace(
        pos=jnp.where(m2, jnp.where(act[:, None], rp.pos[k, li], park), ppl.pos),
        vel=jnp.where(m2, jnp.where(act[:, None], rp.vel[k, li], 0.0), ppl.vel),
        yaw=jnp.where(mine, rp.yaw[k, li], ppl.yaw), active=jnp.where(mine, act, ppl.active),
        mode=jnp.where(mine, MODE_REPLAY, ppl.mode).astype(jnp.int32), replay_t=jnp.asarray(t, jnp.int32))


def start(key: jax.Array, ppl: PeopleState, rp: ReplayArrays, static: Any, avoid: jax.Array) -> PeopleState:
    """People at this case's start step (module docstring, "Time"); ``avoid`` (2, 2): target and robot start."""
    cands = jax.random.randint(key, (static.replay_start_candidates,), 0, rp.n_starts)
    d = jnp.linalg.norm(rp.pos[cands][:, :, None, :] - avoid[None, None], axis=-1)  # (N, L, 2)
    ok = jnp.all(~rp.active[cands][..., None] | (d >= rp.start_clear_m), axis=(1, 2))
    t0 = cands[jnp.where(ok.any(), jnp.argmax(ok), ok.shape[0] - 1)]
    return place(ppl, rp, t0, static)


def steer(ppl: PeopleState, gdir: jax.Array) -> jax.Array:
    """Desired directions (P, 2) with the replayed people's set to their walking direction: the social force
    that others (the target) feel from a person reads it (the ellipse's axis)."""
    v = ppl.vel
    speed = jnp.linalg.norm(v, axis=-1, keepdims=True)
    own = jnp.where(speed > 1e-3, v / jnp.maximum(speed, 1e-3), 0.0)
    return jnp.where((ppl.mode == MODE_REPLAY)[:, None], own, gdir)


def advance(ppl: PeopleState, rp: ReplayArrays, static: Any) -> PeopleState:
    """One control period on: the replayed slots move to their next recorded sample."""
    return place(ppl, rp, ppl.replay_t + 1, static)
