"""Pictures of worlds and episodes (matplotlib, host side): PNG frames and GIF episodes.

People are coloured by state: the target by its true user state (walking blue, standing orange,
sitting green, talking purple), others grey; the robot is a red disc with a heading tick; LIDAR hits are
small dots coloured by what they hit; routes are dashed lines, crowd areas shaded, chairs brown.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from attend_jax.sim.world import CHAIR_RADIUS, World  # noqa: E402
from attend_jax.user_state import UserState  # noqa: E402

STATE_COLOURS = {UserState.WALKING: "tab:blue", UserState.STANDING: "tab:orange",
                 UserState.SITTING: "tab:green", UserState.TALKING: "tab:purple"}


def draw_world(ax: plt.Axes, world: World, routes: bool = True) -> None:
    xmin, ymin, xmax, ymax = world.bounds
    for a in world.crowd_areas:
        ax.add_patch(Rectangle((a[0], a[1]), a[2] - a[0], a[3] - a[1], color="0.92", zorder=0))
    for w in world.walls:
        ax.plot([w[0], w[2]], [w[1], w[3]], color="k", lw=2, zorder=2)
    for d in world.discs:
        ax.add_patch(Circle((d[0], d[1]), d[2], color="0.35", zorder=2))
    for c, body in zip(world.chairs, world.chair_bodies(), strict=True):
        ax.add_patch(Circle((body[0], body[1]), CHAIR_RADIUS, color="saddlebrown", zorder=2))
        ax.plot([c.x], [c.y], marker="s", color="peru", ms=4, zorder=2)
    for t in world.talk_spots:
        ax.plot([t.x], [t.y], marker="*", color="tab:purple", ms=8, alpha=0.5, zorder=1)
    if routes:
        for name, pts in world.routes.items():
            ax.plot(pts[:, 0], pts[:, 1], ls="--", lw=0.8, alpha=0.6, zorder=1, label=name)
    ax.set_xlim(xmin - 0.5, xmax + 0.5)
    ax.set_ylim(ymin - 0.5, ymax + 0.5)
    ax.set_aspect("equal")


def draw_state(ax: plt.Axes, state: object, n_walls: int, n_discs: int, person_radius: float = 0.25,
               robot_radius: float = 0.3, title: str = "") -> None:
    """Draw one env's state (an unbatched :class:`attend_jax.sim.types.EnvState` of numpy or jax arrays)."""
    ppl = state.people
    pos, yaw, active = np.asarray(ppl.pos), np.asarray(ppl.yaw), np.asarray(ppl.active)
    user = UserState(int(np.asarray(state.target.user_state)))
    for p in range(len(pos)):
        if not active[p]:
            continue
        col = STATE_COLOURS[user] if p == 0 else "0.55"
        ax.add_patch(Circle(pos[p], person_radius, color=col, zorder=4))
        ax.plot([pos[p, 0], pos[p, 0] + 0.4 * np.cos(yaw[p])], [pos[p, 1], pos[p, 1] + 0.4 * np.sin(yaw[p])],
                color="k", lw=1, zorder=5)
    pose = np.asarray(state.robot.pose)
    ranges, hit = np.asarray(state.ranges), np.asarray(state.hit)
    ang = pose[2] + 2 * np.pi * np.arange(len(ranges)) / len(ranges)
    pts = pose[:2] + ranges[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    person = hit - (n_walls + n_discs)
    col = np.where(hit < 0, "none", np.where(person < 0, "tab:cyan", np.where(person == 0, "tab:blue", "tab:red")))
    ok = hit >= 0
    ax.scatter(pts[ok, 0], pts[ok, 1], s=1.5, c=list(col[ok]), zorder=3)
    ax.add_patch(Circle(pose[:2], robot_radius, color="tab:red", zorder=6))
    ax.plot([pose[0], pose[0] + 0.5 * np.cos(pose[2])], [pose[1], pose[1] + 0.5 * np.sin(pose[2])],
            color="w", lw=2, zorder=7)
    if title:
        ax.set_title(title, fontsize=9)


def render_png(world: World, state: object, path: str | Path, n_walls: int, n_discs: int,
               title: str = "") -> None:
    fig, ax = plt.subplots(figsize=(8, 6))
    draw_world(ax, world)
    draw_state(ax, state, n_walls, n_discs, title=title or f"{world.name}: user state "
               f"{UserState(int(np.asarray(state.target.user_state))).name.lower()}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_gif(world: World, states: Sequence[object], path: str | Path, n_walls: int, n_discs: int,
               dt: float, every: int = 2, titles: Sequence[str] | None = None) -> None:
    """Render a list of unbatched states (one per step) as an animated GIF (every ``every``-th step)."""
    from PIL import Image

    frames = []
    for i in range(0, len(states), every):
        fig, ax = plt.subplots(figsize=(6, 4.5))
        draw_world(ax, world, routes=False)
        st = states[i]
        user = UserState(int(np.asarray(st.target.user_state))).name.lower()
        title = titles[i] if titles is not None else f"t = {i * dt:5.1f} s   user: {user}"
        draw_state(ax, st, n_walls, n_discs, title=title)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=70)
        plt.close(fig)
        buf.seek(0)
        frames.append(Image.open(buf).convert("P", palette=Image.ADAPTIVE))
    if not frames:
        raise ValueError("render_gif: no states to draw")
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 * dt * every), loop=0)
