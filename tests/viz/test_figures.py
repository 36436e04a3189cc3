"""Smoke test of attend_jax.viz.scene and attend_jax.viz.figures on a tiny real-config scene (90 beams,
20 x 20 maps, the coarsest the config accepts, 5 people slots).

The reset is replaced by ``blank_state`` (a reset compiles for ~17 s); ``place`` sets every field the
figures read.  Besides "a PNG was written", the maps are checked against the scene's hand-computed robot
frame positions: the target at (0.8, 0.6) m lands in the top-left quadrant (row 0 = front, column 0 =
left), the right-hand wall 0.9 m to the robot's right in the right-most columns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from attend_jax.viz.figures import make_figures, reward_fields
from attend_jax.viz.scene import FIG5_SCENE, build_scene, observe

TINY = ("lidar.n_beams=90", "obs.resolution=20", "env.max_people=5", "env.crowd_max=4")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def scene():
    return build_scene("configs/walk.yaml", TINY, FIG5_SCENE, real_reset=False)


def test_maps_follow_the_scene(scene) -> None:
    lm = observe(scene, "lm")
    assert lm.shape == (3, 20, 20)
    n = 20
    # target capsule: centre (0.8, 0.6) m in the robot frame -> row floor((1.25 - 0.8) / (2.5 / 20)) = 3,
    # col floor((1.25 - 0.6) / 0.125) = 5: the front-left quadrant
    rows, cols = np.nonzero(lm[1])
    assert lm[1, 3, 5] == 1.0
    assert rows.max() < n // 2 and cols.max() < n // 2
    # the corridor wall at y = 8.5 m is 0.9 m to the right: col floor((1.25 + 0.9) / 0.125) = 17
    assert lm[0, :, 17].sum() + lm[0, :, 18].sum() >= n // 2
    ldm = observe(scene, "ldm")
    assert np.all(ldm[lm > 0] == 0.0) and np.all(ldm[lm == 0] > 0.0)


def test_figures_write_pngs(scene, tmp_path: Path, monkeypatch) -> None:
    import attend_jax.viz.figures as figs

    monkeypatch.setattr(figs, "build_scene", lambda *a, **k: scene)
    paths = make_figures(tmp_path, reward_step_m=0.1)
    assert set(paths) == {
        "fig5_scene",
        "fig6_local_maps",
        "fig7_distance_maps",
        "fig14_rewards",
        "oi_panorama",
        "lid_vector",
    }
    for p in paths.values():
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000, p


def test_reward_fields_hand_values() -> None:
    axis, f = reward_fields(half_m=2.0, step_m=0.5)
    ix = {round(float(v), 3): i for i, v in enumerate(axis)}
    # robot 2 m in front of the target: eq. (5) gives 1 - d = -1; eqs. (6)/(7) near 0
    assert f["walk, default prior"][ix[0.0], ix[2.0]] == pytest.approx(-1.0)
    # robot 1 m to the target's left: eq. (7)'s peak (d_talk = 1 m, theta = +pi/2) is 1
    assert f["talk"][ix[1.0], ix[0.0]] == pytest.approx(1.0, abs=1e-6)
