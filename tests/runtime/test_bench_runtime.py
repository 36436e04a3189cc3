"""scripts/bench_runtime.py runs as the docs write it (issue 22): no flags, --random-policy, a bad --policy-dir.

Run as subprocesses: the script sets the BLAS thread variables at import, which must not leak into the test
process.  Only the output's shape is checked here, never a timing.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "bench_runtime.py"


def _run(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def test_default_is_the_shipped_policies_from_any_directory(tmp_path):
    res = _run("--json", "--steps", "30", "--actor-reps", "25", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["policy"] == "walk" and out["invalid_steps"] == 0 and out["steps"] == 30
    assert out["input_shape"] == [3, 50, 50] and out["decision_actor"] == "PolicyRunner"
    for key in ("numpy_actor_ms", "numpy_actor_legacy_ms", "onnxruntime_actor_ms", "numpy_over_onnxruntime"):
        assert out[key] > 0
    assert out["decision_ms"]["p50"] <= out["decision_ms"]["p99"] <= out["decision_ms"]["max"]


def test_random_policy_and_legacy_actor():
    # the random policy goes through export_policy with a duck-typed cfg: this crashed on obs.t_pred_s
    res = _run("--json", "--random-policy", "--legacy-actor", "--steps", "20", "--actor-reps", "25")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["decision_actor"] == "legacy" and out["input_shape"] == [3, 50, 50]


def test_missing_policy_dir_is_one_line_and_exit_2(tmp_path):
    res = _run("--json", "--policy-dir", str(tmp_path / "nothing"))
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.startswith("error: ") and "nothing" in res.stderr and len(res.stderr.splitlines()) == 1
