"""Protocol cases as trajectories (issue 6, item 4): the robot's and the target's paths on the test world.

:func:`protocol_trajectories` replays cases of the evaluation protocol exactly (the same reset keys, the same
``fold_in(key(i), t + 1)`` step keys and the same batched policy as :mod:`attend_jax.eval.protocol`), one host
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

from attend_jax.config import Config
from attend_jax.eval.metrics import COLLISION_KINDS
from attend_jax.eval.protocol import get_protocol
from attend_jax.eval.rollout import case_step_keys
from attend_jax.sim.step import collision_kind

#: how an episode ended, in the order :func:`protocol_trajectories` checks the flags
ENDS = ("goal", "collision", "lost", "time_limit")


def protocol_trajectories(policy: str, cfg: Config, cases: Sequence[int], world: str | None = None,
                          max_steps: int | None = None) -> list[dict[str, Any]]:
    """Replay protocol ``cases`` for ``policy``.  Returns one dict per case: ``robot`` (T, 3) poses [m, rad],
    ``target`` (T, 2) positions [m], ``others`` (T, P-1, 2) with NaN for inactive slots, ``user_state`` (T,)
    int, ``waypoint_idx`` (T,) int, the index into ``plan`` (W, 2) [m] of the waypoint the target heads for,
    ``end`` (one of :data:`ENDS`, or ``unfinished``), ``collision_with`` (a name in
    :data:`attend_jax.eval.metrics.COLLISION_KINDS` when the case ended in a collision, else ``None``), ``steps``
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

    from attend_jax.eval.plots import save_figure
    from attend_jax.viz.render import draw_world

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


__all__ = ["ENDS", "plot_trajectories", "protocol_trajectories"]
