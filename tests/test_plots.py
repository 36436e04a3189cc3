"""Outcome bars from protocol reports."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from attend_jax.plots import outcome_fractions, plot_outcome_bars

ROOT = Path(__file__).resolve().parent.parent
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
