"""The paper's pictures, regenerated from the real env: scene, local maps, distance maps, reward fields.

The scene (robot, people, scan and observations) is built by :mod:`attend_jax.viz.scene`
(:func:`~attend_jax.viz.scene.build_scene`, :data:`~attend_jax.viz.scene.FIG5_SCENE`, ground truth with
:data:`~attend_jax.viz.scene.FIGURE_OVERRIDES`); this module draws it.

Figures (``make_figures``; names as in ``docs/figures``):

- ``fig5_scene.png``: the scene from above, +-4 m around the robot, with the local-map window;
- ``fig6_local_maps.png``: (a) obstacles (b) target person (c) other persons, the binary maps (``lm``);
- ``fig7_distance_maps.png``: the same three as local distance maps (``ldm``) with a colour bar;
- ``fig14_rewards.png``: eqs. (5), (6), (7) around a target at the origin facing +x, and eq. (5) with the
  ETH/UCY-fitted companion prior;
- ``oi_panorama.png``: the panoramic-image representation (``oi``);
- ``lid_vector.png``: the LIDAR + person-feature vector (``lid``).

Map pictures use the observation's own layout: row 0 (top) is the robot's front, column 0 (left) its
left, i.e. a view from above with the robot facing up.  Colours follow the paper's Fig. 16: obstacles
blue, target green, other persons red.  Everything here is host-side (matplotlib, Agg backend).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Circle, Patch, Polygon  # noqa: E402

from attend_jax.paths import resolve_path  # noqa: E402
from attend_jax.reward import rewards  # noqa: E402
from attend_jax.reward.prior import CompanionPrior, default_prior, load_prior  # noqa: E402
from attend_jax.viz.render import draw_state, draw_world  # noqa: E402
from attend_jax.viz.scene import FIG5_SCENE, Scene, SceneSpec, build_scene, observe  # noqa: E402

#: paper Fig. 16 colours: obstacles blue, target person green, other persons red
CHANNEL_COLOURS: tuple[str, str, str] = ("tab:blue", "tab:green", "tab:red")
CHANNEL_TITLES: tuple[str, str, str] = ("(a) Obstacles", "(b) Target person", "(c) Other persons")


def _save(fig: plt.Figure, path: str | Path, dpi: int = 130) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def _robot_frame_axes(ax: plt.Axes, window_m: float, robot_radius: float, ylabel: bool = True) -> None:
    """Label a map panel in robot coordinates and draw the robot (centre, heading up = row 0 side)."""
    half = 0.5 * window_m
    ax.add_patch(Circle((0.0, 0.0), robot_radius, fill=False, ec="k", lw=1.0, ls="--", zorder=5))
    ax.annotate(
        "", xy=(0.0, 0.45), xytext=(0.0, 0.0), arrowprops={"arrowstyle": "->", "color": "k"}, zorder=6
    )
    ax.set_xlim(half, -half)
    ax.set_ylim(-half, half)
    ax.set_xlabel("y, robot's left [m]")
    if ylabel:
        ax.set_ylabel("x, robot's front [m]")
    ax.set_aspect("equal")


def plot_scene(scene: Scene, path: str | Path, half_width_m: float = 4.0) -> Path:
    """Fig. 5: the world and the placed people from above, ``half_width_m`` around the robot, with the
    people's velocities (arrows) and the robot's 2.5 m local-map window (dashed square)."""
    st, env, p = scene.state, scene.env, scene.params.physics
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    draw_world(ax, env.world, routes=False)
    draw_state(
        ax,
        st,
        n_walls=p.world.walls.shape[0],
        n_discs=p.world.discs.shape[0],
        person_radius=scene.cfg.people.radius,
        robot_radius=scene.cfg.robot.radius,
    )
    pos, vel, act = (np.asarray(a) for a in (st.people.pos, st.people.vel, st.people.active))
    for i in np.flatnonzero(act):
        if np.hypot(*vel[i]) > 0:
            ax.annotate(
                "",
                xy=pos[i] + vel[i],
                xytext=pos[i],
                zorder=8,
                arrowprops={"arrowstyle": "->", "color": "k", "lw": 1.5},
            )
        ax.text(
            pos[i, 0],
            pos[i, 1] + 0.33,
            "target" if i == 0 else f"person {i}",
            ha="center",
            fontsize=8,
            zorder=9,
        )
    pose = np.asarray(st.robot.pose)
    half = 0.5 * scene.cfg.obs.window_m
    c, s = math.cos(pose[2]), math.sin(pose[2])
    corners = np.array([[half, half], [half, -half], [-half, -half], [-half, half]])
    world_corners = pose[:2] + corners @ np.array([[c, s], [-s, c]])
    ax.add_patch(Polygon(world_corners, closed=True, fill=False, ls="--", ec="k", lw=1.0, zorder=3))
    ax.text(pose[0], pose[1] - 0.55, "robot", ha="center", fontsize=8, zorder=9)
    ax.set_xlim(pose[0] - half_width_m, pose[0] + half_width_m)
    ax.set_ylim(pose[1] - half_width_m, pose[1] + half_width_m)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"Example situation ({env.world.name}): arrows = velocity over 1 s, dashed = local-map window",
        fontsize=9,
    )
    return _save(fig, path)


def plot_local_maps(
    lm: np.ndarray, path: str | Path, window_m: float = 2.5, robot_radius: float = 0.3
) -> Path:
    """Fig. 6: the three binary local maps (3, N, N) side by side, row 0 at the top = robot front."""
    lm = np.asarray(lm)
    n = lm.shape[-1]
    half = 0.5 * window_m
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.3))
    for ch, ax in enumerate(axes):
        cmap = ListedColormap(["white", CHANNEL_COLOURS[ch]])
        ax.imshow(
            lm[ch],
            cmap=cmap,
            vmin=0,
            vmax=1,
            extent=(half, -half, -half, half),
            origin="upper",
            interpolation="nearest",
        )
        _robot_frame_axes(ax, window_m, robot_radius, ylabel=ch == 0)
        ax.set_title(f"{CHANNEL_TITLES[ch]}  ({int(lm[ch].sum())} cells)", fontsize=10)
    fig.suptitle(
        f"Local maps (LM): {window_m} m x {window_m} m, {n} x {n} cells; top = robot front, "
        "left = robot left",
        fontsize=10,
    )
    return _save(fig, path)


def plot_distance_maps(
    ldm: np.ndarray, path: str | Path, window_m: float = 2.5, robot_radius: float = 0.3
) -> Path:
    """Fig. 7: the three local distance maps (3, N, N) (EDT / N) with one shared colour bar."""
    ldm = np.asarray(ldm)
    half = 0.5 * window_m
    vmax = float(ldm.max())
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3), layout="constrained")
    im = None
    for ch, ax in enumerate(axes):
        im = ax.imshow(
            ldm[ch],
            cmap="viridis",
            vmin=0.0,
            vmax=vmax,
            extent=(half, -half, -half, half),
            origin="upper",
            interpolation="nearest",
        )
        _robot_frame_axes(ax, window_m, robot_radius, ylabel=ch == 0)
        ax.set_title(CHANNEL_TITLES[ch], fontsize=10)
    fig.colorbar(im, ax=list(axes), shrink=0.85, label="distance to the nearest occupied cell / map width")
    fig.suptitle("Local distance maps (LDM) of the maps of Fig. 6", fontsize=10)
    return _save(fig, path)


def plot_oi(oi: np.ndarray, path: str | Path, vfov_deg: float = 60.0) -> Path:
    """The panoramic image (3, H, W) as one picture: obstacles blue, target green, others red on white.
    Column c is azimuth 360 c / W deg counter-clockwise from the robot's front (the observation's layout)."""
    oi = np.asarray(oi)
    rgb = np.ones(oi.shape[1:] + (3,))
    for ch in range(3):
        rgb[oi[ch] > 0.5] = matplotlib.colors.to_rgb(CHANNEL_COLOURS[ch])
    fig, ax = plt.subplots(figsize=(12, 2.8))
    ax.imshow(
        rgb,
        extent=(0.0, 360.0, -0.5 * vfov_deg, 0.5 * vfov_deg),
        origin="upper",
        aspect="auto",
        interpolation="nearest",
    )
    ax.set_xticks(np.arange(0, 361, 45))
    ax.set_xlabel("azimuth [deg], 0 = robot front, counter-clockwise (90 = left, 270 = right)")
    ax.set_ylabel("elevation [deg]")
    ax.legend(
        handles=[Patch(color=c, label=t[4:]) for c, t in zip(CHANNEL_COLOURS, CHANNEL_TITLES, strict=True)],
        loc="upper right",
        fontsize=8,
        ncol=3,
    )
    ax.set_title(
        f"Omnidirectional image (OI): {oi.shape[1]} x {oi.shape[2]}, rendered from the scan", fontsize=10
    )
    return _save(fig, path)


def plot_lid(
    lid: np.ndarray, n_beams: int, k_others: int, path: str | Path, hit_kind: np.ndarray | None = None
) -> Path:
    """The LID vector: normalised ranges against beam azimuth (coloured by what each beam hit when
    ``hit_kind`` (n_beams,) is given), and the 4 + 4 k_others person features as bars."""
    lid = np.asarray(lid)
    ranges, feats = lid[:n_beams], lid[n_beams:]
    az = 360.0 * np.arange(n_beams) / n_beams
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(12, 6), gridspec_kw={"height_ratios": [1.4, 1.0]})
    ax0.plot(az, ranges, color="0.6", lw=0.8, zorder=1)
    if hit_kind is not None:
        hk = np.asarray(hit_kind)
        for kind, col, label in (
            (1, CHANNEL_COLOURS[0], "wall / static"),
            (2, CHANNEL_COLOURS[1], "target"),
            (3, CHANNEL_COLOURS[2], "other person"),
        ):
            m = hk == kind
            ax0.scatter(az[m], ranges[m], s=4, color=col, label=label, zorder=2)
        ax0.legend(fontsize=8, loc="upper right")
    ax0.set_xlim(0, 360)
    ax0.set_xticks(np.arange(0, 361, 45))
    ax0.set_xlabel("beam azimuth [deg], 0 = robot front, counter-clockwise")
    ax0.set_ylabel("range / max range")
    ax0.set_title(
        f"LID vector: {n_beams} normalised ranges, then target + {k_others} nearest others", fontsize=10
    )
    names = [
        f"{who} {q}"
        for who in ["target"] + [f"o{k + 1}" for k in range(k_others)]
        for q in ("x", "y", "vx", "vy")
    ]
    cols = [CHANNEL_COLOURS[1] if i < 4 else CHANNEL_COLOURS[2] for i in range(len(feats))]
    ax1.bar(np.arange(len(feats)), feats, color=cols)
    ax1.axhline(0.0, color="k", lw=0.5)
    ax1.set_xticks(np.arange(len(feats)))
    ax1.set_xticklabels(names[: len(feats)], rotation=90, fontsize=7)
    ax1.set_ylabel("x, y / 5 m;  vx, vy / 2 m/s")
    fig.tight_layout()
    return _save(fig, path)


def reward_fields(
    half_m: float = 2.5,
    step_m: float = 0.02,
    priors: dict[str, CompanionPrior] | None = None,
    params: rewards.RewardParams | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Relative-position rewards on a grid of robot positions around a target at the origin facing +x.

    Returns:
      ``(axis, fields)``: ``axis`` (G,) m, the grid coordinates (both axes); ``fields`` maps a label to a
      (G, G) float32 array indexed ``[iy, ix]`` (rows = y): ``walk`` eq. (5) per prior in ``priors``
      (default: the SPEC prior), ``sit`` eq. (6), ``talk`` eq. (7), constants from ``params``.
    """
    params = rewards.RewardParams.from_config() if params is None else params
    priors = {"default prior": default_prior()} if priors is None else priors
    axis = np.arange(-half_m, half_m + 0.5 * step_m, step_m)
    xx, yy = np.meshgrid(axis, axis, indexing="xy")

    @jax.jit
    def evaluate(x: jax.Array, y: jax.Array, priors: dict, p: rewards.RewardParams) -> dict[str, jax.Array]:
        out = {f"walk, {name}": rewards.position_walk(x, y, prior, p.far_m) for name, prior in priors.items()}
        out["sit"] = rewards.position_sit(x, y, p.d_sit, p.theta_sit, p.s_d, p.s_th)
        out["talk"] = rewards.position_talk(x, y, p.d_talk, p.theta_talk, p.s_d, p.s_th)
        return out

    fields = evaluate(jnp.asarray(xx, jnp.float32), jnp.asarray(yy, jnp.float32), priors, params)
    return axis, {k: np.asarray(v) for k, v in fields.items()}


_EQS = {"walk": "eq. (5) walking / standing", "sit": "eq. (6) sitting", "talk": "eq. (7) talking"}


def plot_rewards(
    path: str | Path,
    priors: dict[str, CompanionPrior] | None = None,
    half_m: float = 2.5,
    step_m: float = 0.02,
    person_radius: float = 0.25,
) -> Path:
    """Fig. 14 (b)(c)(d): the relative-position reward fields (:func:`reward_fields`), the target as a green
    circle at the origin and a red line for its orientation (+x).  Walk panels first, then sit, talk."""
    axis, fields = reward_fields(half_m, step_m, priors)
    walks = [k for k in fields if k.startswith("walk")]
    order = [walks[0], "sit", "talk", *walks[1:]]  # the paper's (b) walk (c) sit (d) talk, other priors after
    fig, axes = plt.subplots(1, len(order), figsize=(4.6 * len(order), 4.4), layout="constrained")
    ext = (axis[0], axis[-1], axis[0], axis[-1])
    for i, (ax, name) in enumerate(zip(np.atleast_1d(axes), order, strict=True)):
        f = fields[name]
        im = ax.imshow(f, origin="lower", extent=ext, cmap="jet", interpolation="bilinear")
        fig.colorbar(im, ax=ax, shrink=0.8)
        ax.add_patch(Circle((0.0, 0.0), person_radius, color="limegreen", ec="k", zorder=3))
        ax.plot([0.0, 0.6], [0.0, 0.0], color="red", lw=2.5, zorder=4)
        base = name.split(",")[0]
        extra = name.split(", ", 1)[1] if "," in name else ""
        ax.set_title(f"({chr(ord('b') + i)}) {_EQS[base]}" + (f"\n{extra}" if extra else ""), fontsize=10)
        ax.set_xlabel("x, target's front [m]")
        ax.set_ylabel("y, target's left [m]")
        ax.set_aspect("equal")
    fig.suptitle(
        "Relative-position rewards of the robot around the target (green, facing the red line)", fontsize=10
    )
    return _save(fig, path)


def make_figures(
    out_dir: str | Path = "docs/figures",
    config: str | Path = "configs/walk.yaml",
    overrides: Sequence[str] = (),
    prior: str | Path | None = "configs/companion_prior_ethucy.yaml",
    spec: SceneSpec = FIG5_SCENE,
    seed: int = 0,
    real_reset: bool = True,
    reward_step_m: float = 0.02,
) -> dict[str, Path]:
    """Write every figure of the module docstring into ``out_dir``; returns name -> path.

    ``prior``: the fitted companion prior of the 4th reward panel (None: only the SPEC default).
    """
    out = Path(out_dir)
    scene = build_scene(config, overrides, spec, seed, real_reset)
    cfg = scene.cfg
    window, r_robot = cfg.obs.window_m, cfg.robot.radius
    paths = {
        "fig5_scene": plot_scene(scene, out / "fig5_scene.png"),
        "fig6_local_maps": plot_local_maps(
            observe(scene, "lm"), out / "fig6_local_maps.png", window, r_robot
        ),
        "fig7_distance_maps": plot_distance_maps(
            observe(scene, "ldm"), out / "fig7_distance_maps.png", window, r_robot
        ),
        "oi_panorama": plot_oi(observe(scene, "oi"), out / "oi_panorama.png", cfg.obs.oi_vfov_deg),
        "lid_vector": plot_lid(
            observe(scene, "lid"),
            cfg.lidar.n_beams,
            cfg.obs.k_others,
            out / "lid_vector.png",
            hit_kind=np.asarray(scene.sensing.hit_kind),
        ),
    }
    priors = {"SPEC default prior": default_prior()}
    if prior is not None:
        priors[f"ETH/UCY prior ({Path(prior).name})"] = load_prior(resolve_path(str(prior)))
    paths["fig14_rewards"] = plot_rewards(
        out / "fig14_rewards.png", priors, step_m=reward_step_m, person_radius=cfg.people.radius
    )
    return paths
