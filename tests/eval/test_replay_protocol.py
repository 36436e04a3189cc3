"""The protocol with a replayed real crowd (evaluate.py --crowd-replay): config, report and case list on a tiny
hand-made scene, and the CLI's one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from attend_jax.eval.protocol import evaluate, protocol_config

ROOT = Path(__file__).resolve().parents[2]
STEPS = 30


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    """Two walkers crossing a 10 m x 6 m scene and one standing, 12 s at 0.4 s per frame (stride 10)."""
    d = tmp_path_factory.mktemp("scenes") / "tinyplaza"
    d.mkdir()
    rows = []
    for k in range(31):
        rows += [[1 + 10 * k, 1, 0.33 * k, 0.0, 1.0, 0, 0, 0], [1 + 10 * k, 2, 10.0 - 0.33 * k, 0.0, 6.0, 0, 0, 0],
                 [1 + 10 * k, 3, 5.0, 0.0, 3.5, 0, 0, 0]]
    np.savetxt(d / "obsmat.txt", np.array(rows), fmt="%.6e")
    return d


def test_protocol_config_for_a_replay(scene):
    cfg = protocol_config("geometric", crowd_replay=str(scene))
    # three lanes plus the target; the default 12 slots suffice; the open world draws the route per case
    assert cfg.env.max_people == 12 and not cfg.env.designated_route
    assert protocol_config("geometric", crowd_replay=str(scene), world="env2").env.designated_route


def test_protocol_runs_a_replayed_crowd(scene):
    cfg = protocol_config("geometric", crowd_replay=str(scene), overrides=("lidar.n_beams=90",))
    report, _ = evaluate("geometric", cfg, trials=3, max_steps=STEPS, chunk=15, crowd_replay=str(scene))
    assert report["world"] == "tinyplaza-open" and report["crowd_replay"] == "tinyplaza"
    assert report["case_list_version"].startswith("cases-v3-replay-tinyplaza-walk-n3-")
    assert report["trials"] == 3
    assert report["min_dist_others_m"]["mean_of_episode_min"] is not None  # the replayed people are others
    # the same cases again give the same numbers
    again, _ = evaluate("geometric", cfg, trials=3, max_steps=STEPS, chunk=15, crowd_replay=str(scene))
    assert again == report


def test_cli_errors_are_one_line(tmp_path):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "obsmat.txt").write_text("1 2 3\n")
    for folder, msg in ((tmp_path / "none", "no obsmat.txt"), (tmp_path / "bad", "expected 8 columns")):
        r = subprocess.run([sys.executable, str(ROOT / "scripts/evaluate.py"), "--crowd-replay", str(folder),
                            "--trials", "2"], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 2 and r.stderr.startswith("error: ") and msg in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1
