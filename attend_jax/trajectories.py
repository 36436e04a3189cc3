"""Protocol cases as trajectories (issue 6, item 4): the robot's and the target's paths on the test world.

:func:`protocol_trajectories` replays cases of the evaluation protocol exactly (the same reset keys, the same
``fold_in(key(i), t + 1)`` step keys and the same batched policy as :mod:`attend_jax.evaluation`), one host
step at a time, and records the positions until each case's episode ends.  :func:`plot_trajectories` draws
them on the world map, one panel per case.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.agents.ddpg.evaluate import case_step_keys
from attend_jax.config import Config
from attend_jax.evaluation import COLLISION_KINDS, get_protocol
from attend_jax.sim import collision_kind

#: how an episode ended, in the order :func:`protocol_trajectories` checks the flags
ENDS = ("goal", "collision", "lost", "time_limit")


def protocol_trajectories(policy: str, cfg: Config, cases: Sequence[int], world: str | None = None,
                          max_steps: int | None = None) -> list[dict[str, Any]]:
    """Replay protocol ``cases`` for ``policy``.  Returns one dict per case: ``robot`` (T, 3) poses [m, rad],
    ``target`` (T, 2) positions [m], ``others`` (T, P-1, 2) with NaN for inactive slots, ``user_state`` (T,)
    int, ``waypoint_idx`` (T,) int, the index into ``plan`` (W, 2) [m] of the waypoint the target heads for,
    ``end`` (one of :data:`ENDS`, or ``unfinished``), ``collision_with`` (a name in
    :data:`attend_jax.evaluation.COLLISION_KINDS` when the case ended in a collision, else ``None``), ``steps``
    and ``dt`` [s].  Row 0 is the reset state."""
    proto = get_protocol(policy, cfg, world, max_steps)
    env, params, act = proto.env, proto.params, proto.batch_policy
    ids = jnp.asarray(list(cases), jnp.int32)
    keys, obs, states = proto.reset(ids)
    core = jax.vmap(env._step_core, in_axes=(0, 0, 0, None))

    @jax.jit
    def step(t: jax.Array, obs: jax.Array, states: Any) -> tuple:
        k = case_step_keys(keys, t)
        obs, new, _, term, trunc, info, _ = core(k, states, act(obs, states), params)
        flags = jnp.stack([info["success"], info["collision"], info["lost"], trunc], -1)
        kind = jax.vmap(lambda st: collision_kind(st.robot.pose, st.people, st.discs, params.physics))(new)
        return obs, new, term | trunc, flags, kind

    def snap(s: Any) -> tuple:
        others = np.where(np.asarray(s.people.active)[:, 1:, None], np.asarray(s.people.pos[:, 1:]), np.nan)
        return (np.asarray(s.robot.pose), np.asarray(s.people.pos[:, 0]), others, np.asarray(s.target.user_state),
                np.asarray(s.target.idx))

    n = len(cases)
    rec = [snap(states)]
    done = np.zeros(n, bool)
    length = np.full(n, -1)
    end = ["unfinished"] * n
    hit: list[str | None] = [None] * n
    for t in range(proto.max_steps):
        obs, states, d, flags, kind = step(jnp.int32(t), obs, states)
        rec.append(snap(states))
        d, flags, kind = np.asarray(d), np.asarray(flags), np.asarray(kind)
        for i in np.flatnonzero(d & ~done):
            length[i] = t + 1
            end[i] = next((e for e, f in zip(ENDS, flags[i], strict=True) if f), "unfinished")
            hit[i] = COLLISION_KINDS[int(kind[i])] if end[i] == "collision" else None
        done |= d
        if done.all():
            break
    out = []
    for i in range(n):
        stop = (length[i] if length[i] >= 0 else len(rec) - 1) + 1
        out.append({"case": int(cases[i]), "robot": np.stack([r[0][i] for r in rec[:stop]]),
                    "target": np.stack([r[1][i] for r in rec[:stop]]),
                    "others": np.stack([r[2][i] for r in rec[:stop]]),
                    "user_state": np.array([r[3][i] for r in rec[:stop]]),
                    "waypoint_idx": np.array([r[4][i] for r in rec[:stop]]),
                    "plan": np.asarray(states.target.plan[i])[:int(states.target.plan_len[i])], "end": end[i],
                    "collision_with": hit[i], "steps": stop - 1,
                    "dt": float(params.physics.sim.dt)})
    return out


def plot_trajectories(world: Any, trajs: Sequence[dict[str, Any]], path: str | Path, title: str = "",
                      cols: int = 2) -> Path:
    """One panel per case on the world map: the target's path (orange), the robot's (blue, its heading every
    2 s), the other people's (faint grey) and the end (star goal, cross collision, circle lost)."""
    import matplotlib.pyplot as plt

    from attend_jax.plots import save_figure
    from attend_jax.render import draw_world

    rows = -(-len(trajs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 5.0 * rows), squeeze=False)
    marker = {"goal": ("*", "tab:green"), "collision": ("X", "tab:red"), "lost": ("o", "tab:red"),
              "time_limit": ("s", "0.3"), "unfinished": ("s", "0.3")}
    for ax, tr in zip(axes.ravel(), trajs, strict=False):
        draw_world(ax, world, routes=False)
        for j in range(tr["others"].shape[1]):
            ax.plot(tr["others"][:, j, 0], tr["others"][:, j, 1], color="0.6", lw=0.6, alpha=0.5, zorder=2)
        ax.plot(tr["target"][:, 0], tr["target"][:, 1], color="tab:orange", lw=2.0, label="target", zorder=3)
        r = tr["robot"]
        ax.plot(r[:, 0], r[:, 1], color="tab:blue", lw=1.5, label="robot", zorder=4)
        q = r[::max(1, round(2.0 / tr["dt"]))]
        ax.quiver(q[:, 0], q[:, 1], np.cos(q[:, 2]), np.sin(q[:, 2]), color="tab:blue", scale=25, width=0.004,
                  zorder=4)
        m, c = marker[tr["end"]]
        ax.plot([r[-1, 0]], [r[-1, 1]], marker=m, color=c, ms=12, zorder=5)
        ax.set_title(f"case {tr['case']}: {tr['end']} after {tr['steps'] * tr['dt']:.1f} s", fontsize=10)
    for ax in axes.ravel()[len(trajs):]:
        ax.axis("off")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def target_motion_before_end(tr: dict[str, Any], recent_s: float = 0.5, earlier_s: tuple[float, float] = (1.5, 2.0)
                             ) -> dict[str, Any] | None:
    """How the target moved just before a case ended: ``swing_deg``, the angle between its displacement over
    the last ``recent_s`` and over the span ``earlier_s`` [s] before the end (0 = straight on, 180 = walking
    back); ``speed_ratio``, its mean speed over the first span over that of the second; ``end_xy`` [m], where
    it stood; ``dist_m``, robot to target at the end.  ``None`` when the episode is shorter than
    ``earlier_s[1]`` or the target hardly moved in the earlier span (its direction is undefined)."""
    dt, tgt = tr["dt"], tr["target"]
    k = len(tgt) - 1
    n_r, n_a, n_b = (round(x / dt) for x in (recent_s, *earlier_s))
    if k < n_b:
        return None
    recent, earlier = tgt[k] - tgt[k - n_r], tgt[k - n_a] - tgt[k - n_b]
    v_recent, v_earlier = np.linalg.norm(recent) / (n_r * dt), np.linalg.norm(earlier) / ((n_b - n_a) * dt)
    if v_earlier < 0.1:  # m/s
        return None
    if v_recent < 1e-6:
        swing = 0.0
    else:
        cross = earlier[0] * recent[1] - earlier[1] * recent[0]
        swing = float(np.degrees(abs(np.arctan2(cross, float(np.dot(earlier, recent))))))
    return {"case": tr["case"], "swing_deg": swing, "speed_ratio": float(v_recent / v_earlier),
            "end_xy": [float(x) for x in tgt[k]], "dist_m": float(np.linalg.norm(tgt[k] - tr["robot"][k, :2]))}


def collision_context(trajs: Sequence[dict[str, Any]], swing_deg: float = 30.0, slow_ratio: float = 0.5
                      ) -> dict[str, Any]:
    """Sort the collisions of replayed cases (:func:`protocol_trajectories`) by what the target did before.

    Which collisions were with the target is each case's ``collision_with`` (the protocol's
    :func:`attend_jax.sim.collision_kind`).  Each such case is ``turned`` when the target's
    heading swung by more than ``swing_deg`` over the last 2 s (:func:`target_motion_before_end`: a corner,
    or a walker pushing it aside or back), else ``slowed`` when its speed fell below ``slow_ratio`` of the
    earlier speed, else ``straight``; ``short`` when the episode was too short to tell."""
    out: dict[str, Any] = {"collisions": 0, "with_target": 0, "with_others": 0,
                           "target": {"turned": [], "slowed": [], "straight": [], "short": []}}
    for tr in trajs:
        if tr["end"] != "collision":
            continue
        out["collisions"] += 1
        if tr["collision_with"] != "target":
            out["with_others"] += 1
            continue
        out["with_target"] += 1
        m = target_motion_before_end(tr)
        kind = ("short" if m is None else "turned" if m["swing_deg"] > swing_deg
                else "slowed" if m["speed_ratio"] < slow_ratio else "straight")
        out["target"][kind].append(m if m is not None else {"case": tr["case"]})
    return out


def target_backward(tr: dict[str, Any], speed_mps: float = 0.2, min_s: float = 0.5) -> dict[str, Any] | None:
    """Whether the target walked backwards: its velocity (finite differences of ``target``) along the
    direction to the waypoint it heads for (``plan[waypoint_idx]``) below ``-speed_mps`` for at least
    ``min_s`` in a row.  Returns ``{"case", "longest_s", "total_s", "peak_mps"}`` (peak: the fastest
    backward speed [m/s]) or ``None`` when it never did."""
    tgt, dt = tr["target"], tr["dt"]
    if len(tgt) < 2:
        return None
    v = np.diff(tgt, axis=0) / dt
    g = tr["plan"][tr["waypoint_idx"][:-1]] - tgt[:-1]
    g = g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-6)
    along = np.sum(v * g, axis=-1)
    back = along < -speed_mps
    longest = run = 0
    for b in back:
        run = run + 1 if b else 0
        longest = max(longest, run)
    if longest * dt < min_s - 1e-9:
        return None
    return {"case": tr["case"], "longest_s": float(longest * dt), "total_s": float(back.sum() * dt),
            "peak_mps": float(-along.min())}


def backward_summary(trajs: Sequence[dict[str, Any]], speed_mps: float = 0.2, min_s: float = 0.5
                     ) -> dict[str, Any]:
    """How the cases in which the target walked backwards (:func:`target_backward`) ended, against the rest:
    ``{"cases", "ends_with", "ends_without", "peak_mps_median", "rows"}``."""
    rows, with_, without = [], dict.fromkeys(ENDS + ("unfinished",), 0), dict.fromkeys(ENDS + ("unfinished",), 0)
    for tr in trajs:
        b = target_backward(tr, speed_mps, min_s)
        (with_ if b else without)[tr["end"]] += 1
        if b:
            rows.append(b)
    return {"cases": len(rows), "ends_with": with_, "ends_without": without,
            "peak_mps_median": float(np.median([r["peak_mps"] for r in rows])) if rows else None, "rows": rows}


__all__ = ["ENDS", "backward_summary", "collision_context", "plot_trajectories", "protocol_trajectories",
           "target_backward", "target_motion_before_end"]
