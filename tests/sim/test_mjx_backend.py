"""MJX backend: MJCF structure, a vmapped 256-env rollout with no NaN, a wall stop, and command tracking.

All physics checks share one batch (one compile): env 0 drives straight at a wall, env 1 drives a circle in
free space, the rest get random commands from random free poses.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from mjx_worlds import room  # noqa: E402

from attend_jax.config import RobotConfig  # noqa: E402
from attend_jax.sim.mjx import MJXBackend, MJXRobotSpec, world_to_mjcf  # noqa: E402
from attend_jax.sim.world import WALL_HEIGHT  # noqa: E402

#: the compile of the vmapped MJX step alone takes ~45 s on the 2 shared cores: every physics test is slow
pytestmark_slow = pytest.mark.slow

N_ENVS = 256
N_STEPS = 30  # 3 s: the wall env needs ~1.6 s to reach the wall, the circle env ~1.3 s of transient
P = 2


def test_mjcf_structure() -> None:
    """Geom counts, shapes and sizes against the world file, checked on the compiled MjModel."""
    w = room()
    m = mujoco.MjModel.from_xml_string(world_to_mjcf(w, RobotConfig(), 3))
    names = [m.geom(i).name for i in range(m.ngeom)]
    walls = [i for i, n in enumerate(names) if n.startswith("wall_")]
    discs = [i for i, n in enumerate(names) if n.startswith("disc_")]
    people = [i for i, n in enumerate(names) if n.startswith("person_")]
    assert (len(walls), len(discs), len(people)) == (len(w.walls), len(w.all_discs()), 3)
    assert m.nmat >= 1  # mjx.ray needs a material
    for i, (x1, y1, x2, y2) in zip(walls, w.walls, strict=True):
        assert m.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(m.geom_size[i][[0, 2]], [0.5 * math.hypot(x2 - x1, y2 - y1), 0.5 * WALL_HEIGHT])
        np.testing.assert_allclose(m.geom_pos[i][:2], [0.5 * (x1 + x2), 0.5 * (y1 + y2)], atol=1e-9)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for i, (x, y, r, h) in zip(discs, w.all_discs(), strict=True):
        assert m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE
        np.testing.assert_allclose(m.geom_size[i][:2], [r, 0.5 * h])
        np.testing.assert_allclose(d.geom_xpos[i], [x, y, 0.5 * h], atol=1e-9)
    chassis = names.index("chassis")
    assert m.geom_type[chassis] == mujoco.mjtGeom.mjGEOM_CAPSULE and m.geom_size[chassis][0] == 0.30
    assert m.nu == 2 and all(m.actuator_forcelimited)
    # total mass as documented, and the torque limit that gives the stated linear acceleration limit
    spec = MJXRobotSpec()
    robot_mass = sum(m.body_mass[m.body(n).id] for n in ("robot", "wheel_l", "wheel_r"))
    assert robot_mass == pytest.approx(32.0)
    assert m.actuator_forcerange[0][1] == pytest.approx(1.0 * 32.8 * 0.08 / 2.0)
    assert spec.max_angular_accel(0.30) == pytest.approx(4.487, abs=1e-3)


@pytest.fixture(scope="module")
def rollout():
    w = room()
    be = MJXBackend(w, max_people=P)
    rng = np.random.default_rng(0)
    poses = np.stack([rng.uniform(1.0, 8.0, N_ENVS), rng.uniform(1.0, 5.0, N_ENVS),
                      rng.uniform(-math.pi, math.pi, N_ENVS)], axis=1)
    cmds = np.stack([rng.uniform(-1.2, 1.2, N_ENVS), rng.uniform(-math.pi / 2, math.pi / 2, N_ENVS)], axis=1)
    poses[0], cmds[0] = (2.0, 4.0, math.pi), (1.2, 0.0)  # 1.7 m from the west wall (x = 0), full speed at it
    poses[1], cmds[1] = (5.0, 3.5, 0.0), (0.5, 0.4)  # circle of radius 1.25 m in free space
    # people: a person standing in front of env 2 (it drives into them), the other slot parked
    poses[2], cmds[2] = (5.0, 6.0, 0.0), (0.8, 0.0)
    ppl = np.zeros((N_ENVS, P, 2), np.float32)
    ppl[:, 0] = (11.0, 7.0)
    ppl[2, 0] = (6.2, 6.0)
    active = np.zeros((N_ENVS, P), bool)
    active[:, 0] = True
    reset = jax.jit(jax.vmap(be.reset))
    step = jax.jit(jax.vmap(be.step, in_axes=(0, 0, 0, None, 0)))
    d = reset(jnp.asarray(poses, jnp.float32), jnp.asarray(ppl), jnp.asarray(active))
    out = {"pose": [], "col": [], "vel": [], "finite": []}
    velocity = jax.jit(jax.vmap(be.velocity))
    for _ in range(N_STEPS):
        d, pose, col = step(d, jnp.asarray(cmds, jnp.float32), jnp.asarray(ppl), 0.1, jnp.asarray(active))
        out["pose"].append(np.asarray(pose))
        out["col"].append(np.asarray(col))
        out["vel"].append(np.asarray(velocity(d)))
        out["finite"].append(bool(np.isfinite(np.asarray(d.qpos)).all() & np.isfinite(np.asarray(d.qvel)).all()))
    return {k: np.stack(v) for k, v in out.items()}


@pytestmark_slow
def test_batch_has_no_nan(rollout) -> None:
    assert rollout["finite"].all()
    assert np.isfinite(rollout["pose"]).all()
    assert (np.abs(rollout["pose"][..., 2]) <= math.pi).all()


@pytestmark_slow
def test_wall_stops_robot(rollout) -> None:
    x = rollout["pose"][:, 0, 0]
    # free run would end near 2.0 - 3.0 = -1.0 m; the chassis (r = 0.30) must stop at the wall x = 0
    assert x.min() > 0.30 - 0.02
    assert rollout["col"][:, 0].any()  # the contact is reported
    hit = int(np.argmax(rollout["col"][:, 0]))
    assert x[hit] < 0.30 + 0.02  # ...when the chassis touches the wall, not before
    assert not rollout["col"][: hit, 0].any()
    last = rollout["pose"][-1, 0]
    assert abs(last[1] - 4.0) < 0.05  # head-on: no sliding along the wall
    assert abs((last[2] - math.pi + math.pi) % (2 * math.pi) - math.pi) < 0.05  # nor turning


@pytestmark_slow
def test_person_contact_stops_robot(rollout) -> None:
    x = rollout["pose"][:, 2, 0]
    assert rollout["col"][:, 2].any()
    assert x.max() < 6.2 - 0.55 + 0.02  # person disc 0.25 + chassis 0.30


@pytestmark_slow
def test_command_tracking_in_free_space(rollout) -> None:
    vel = rollout["vel"][15:, 1]  # after the 1.5 s transient (accel limit 1.0 m/s^2 -> 0.5 m/s in 0.5 s)
    np.testing.assert_allclose(vel.mean(axis=0), [0.5, 0.4], atol=0.02)
    assert np.abs(vel - [0.5, 0.4]).max() < 0.05
    assert not rollout["col"][:, 1].any()
    # the pose follows the measured twist: distance from the circle centre stays ~ v / omega = 1.25 m
    pose = rollout["pose"][15:, 1]
    heading = pose[:, 2]
    centre = pose[:, :2] + 1.25 * np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    assert np.ptp(centre, axis=0).max() < 0.05


@pytestmark_slow
def test_acceleration_limit_is_physical(rollout) -> None:
    """The first steps of the wall env accelerate at ~ the documented 1.0 m/s^2 limit, never above."""
    v = rollout["vel"][:10, 0, 0]
    acc = np.diff(np.concatenate([[0.0], v])) / 0.1
    assert acc.max() < 1.0 + 0.05
    assert acc[1:8].mean() > 0.8
