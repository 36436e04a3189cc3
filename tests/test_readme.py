"""The README's first lines are the two commands a new user runs, and CI runs exactly the test one."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _readme_commands() -> list[str]:
    lines = ROOT.joinpath("README.md").read_text().splitlines()
    start = lines.index("```bash")
    end = lines.index("```", start + 1)
    return [ln for ln in lines[start + 1:end] if ln and not ln.startswith("#")]


def test_readme_starts_with_the_two_commands() -> None:
    head = ROOT.joinpath("README.md").read_text().splitlines()[:8]
    assert "```bash" in head
    cmds = _readme_commands()
    assert len(cmds) == 2
    assert 'pip install -e ".[dev]"' in cmds[0] and "scripts/train.py --config configs/" in cmds[0]
    assert 'pip install -e ".[dev]"' in cmds[1] and "pytest" in cmds[1]


def test_ci_runs_the_readme_test_command() -> None:
    ci = ROOT.joinpath(".ci/run").read_text().splitlines()
    assert _readme_commands()[1] in ci
