"""Outcome bars from protocol reports."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from attend_jax.eval.plots import outcome_fractions, plot_outcome_bars

ROOT = Path(__file__).resolve().parents[2]
REPORTS = {"a": {"trials": 10, "goal": 5, "collision": 3, "lost": 2, "case_list_version": "v"},
           "b": {"trials": 4, "goal": 0, "collision": 1, "lost": 4, "case_list_version": "v"}}


def test_fractions_and_png(tmp_path: Path) -> None:
    np.testing.assert_allclose(outcome_fractions(REPORTS), [[0.5, 0.3, 0.2], [0.0, 0.25, 1.0]])
    out = tmp_path / "bars.png"
    frac = plot_outcome_bars(REPORTS, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_allclose(frac, outcome_fractions(REPORTS))
    with pytest.raises(ValueError, match="'c'"):
        outcome_fractions({"c": {"goal": 1}})


def test_cli(tmp_path: Path) -> None:
    f = tmp_path / "a.json"
    f.write_text(json.dumps(REPORTS["a"]))
    cmd = [sys.executable, str(ROOT / "scripts/plot_outcomes.py"), "--report", f"a={f}", "--out", str(tmp_path / "o.png")]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0 and json.loads(r.stdout) == {"a": [0.5, 0.3, 0.2]}
    r = subprocess.run(cmd[:3] + [f"a={tmp_path / 'none.json'}"] + cmd[4:], capture_output=True, text=True)
    assert r.returncode == 2 and "none.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    for bad, what in (("a", "expected LABEL=FILE"), (f"c={tmp_path / 'c.json'}", "'c'")):
        (tmp_path / "c.json").write_text(json.dumps({"goal": 1}))
        r = subprocess.run(cmd[:3] + [bad] + cmd[4:], capture_output=True, text=True)
        assert r.returncode == 2 and what in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_curves_cli_reports_time_to_threshold(tmp_path: Path) -> None:
    """plot_curves.py: the in-training evaluations of a log, the wall time of the first one at the threshold."""
    run = tmp_path / "run"
    run.mkdir()
    recs = [{"env_steps": 1000, "env_steps_per_s": 100.0}, {"env_steps": 1000, "eval/success_rate": 0.25,
                                                           "eval/return": -5.0},
            {"env_steps": 3000, "env_steps_per_s": 50.0}, {"env_steps": 3000, "eval/success_rate": 0.5,
                                                          "eval/return": -2.0}]
    (run / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    cmd = [sys.executable, str(ROOT / "scripts/plot_curves.py"), "--run", f"w={run}", "--out",
           str(tmp_path / "c.png"), "--threshold", "0.5"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)["runs"]["w"]
    # wall: 1000 steps at 100/s = 10 s, then 2000 more at 50/s = 40 s more
    assert [e["wall_s"] for e in out["evals"]] == [10.0, 50.0] and out["wall_s_to_0.5"] == 50.0
    assert out["best_success_rate"] == 0.5 and (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    r = subprocess.run(cmd[:3] + [f"w={tmp_path}"] + cmd[4:], capture_output=True, text=True)
    assert r.returncode == 2 and "no log.jsonl" in r.stderr and len(r.stderr.strip().splitlines()) == 1
