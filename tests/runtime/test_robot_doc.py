"""docs/ROBOT.md's commands run: its python example step, and the replay commands that tests/runtime/test_bag.py
runs through the same entry point (``attend_jax.runtime.bag.main``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "ROBOT.md"


def _bash_blocks() -> list[str]:
    text = DOC.read_text()
    return [b.split("```", 1)[0] for b in text.split("```bash\n")[1:]]


def test_the_python_example_runs_and_gives_a_valid_step():
    (block,) = [b for b in _bash_blocks() if b.startswith("python - <<'EOF'")]
    code = block.split("<<'EOF'\n", 1)[1].rsplit("EOF", 1)[0]
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "'reason': None" in res.stdout and "'scan_no_return': 120" in res.stdout and "'scan_blind': 0" in res.stdout


def test_the_replay_and_onnx_commands_name_what_exists():
    cmds = "\n".join(_bash_blocks())
    assert "python scripts/run_bag.py --write-demo /tmp/demo_bag" in cmds
    assert "python scripts/run_bag.py --bag /tmp/demo_bag --policies policies --out /tmp/demo_replay" in cmds
    assert "python scripts/export_onnx.py /tmp/robot_policies --check" in cmds
    for path in ("scripts/run_bag.py", "scripts/export_onnx.py", "policies/walk/policy.json", "policies/sit/policy.json",
                 "policies/talk/policy.json", "attend_jax/runtime/msg/PersonTracks.msg",
                 "attend_jax/runtime/msg/PersonTrack.msg"):
        assert (ROOT / path).is_file(), path
    res = subprocess.run([sys.executable, "scripts/run_bag.py", "--help"], capture_output=True, text=True, timeout=120,
                         cwd=ROOT)
    assert res.returncode == 0 and "--write-demo" in res.stdout and "--mount" in res.stdout
