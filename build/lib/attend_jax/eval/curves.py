"""In-training evaluation curves of training runs: read from ``log.jsonl``, plotted, and the wall time to a
success threshold (``scripts/plot_curves.py``, the Tables III/IV curves of :mod:`attend_jax.eval.reproduce`).

**Wall time** of a training curve is reconstructed from ``log.jsonl``: each window record's duration is
(its env steps - the previous window record's) / its ``env_steps_per_s``, which covers compile,
in-training evaluation and checkpoint time.  After a resume the first window's duration is approximate.
"""

from __future__ import annotations

import json
from pathlib import Path


def read_curves(run_dir: str | Path) -> dict[str, list[float]]:
    """In-training evaluation curve of a run: ``env_steps``, ``wall_s`` (reconstructed, see the module
    docstring), ``success_rate`` and ``return`` per evaluation in ``log.jsonl``, plus the run's final
    evaluation from ``train_summary.json`` when the log does not hold one at the last step.  Records
    written again after a resume replace the earlier ones from the same steps on.  A record that carries
    its own ``wall_s`` (a DAgger iteration) keeps it."""
    run = Path(run_dir)
    windows: list[dict] = []
    evals: list[dict] = []
    log = run / "log.jsonl"
    for line in (log.read_text().splitlines() if log.is_file() else []):
        if not line.strip():
            continue
        rec = json.loads(line)
        lst = evals if "eval/return" in rec else windows if "env_steps_per_s" in rec else None
        if lst is None:
            continue
        if lst is windows and windows and windows[-1]["env_steps"] >= rec["env_steps"]:
            # a resume: evaluations logged past this point before the interruption are stale (an evaluation
            # at exactly this step was logged just before this record, after the resume)
            evals[:] = [e for e in evals if e["env_steps"] <= rec["env_steps"]]
        while lst and lst[-1]["env_steps"] >= rec["env_steps"]:
            lst.pop()
        lst.append(rec)
    steps_w, wall_w = [0.0], [0.0]
    for rec in windows:
        sps = float(rec["env_steps_per_s"])
        dt = (rec["env_steps"] - steps_w[-1]) / sps if sps > 0 else 0.0
        steps_w.append(float(rec["env_steps"]))
        wall_w.append(wall_w[-1] + max(dt, 0.0))

    def wall_at(s: float) -> float:
        import numpy as np

        return float(np.interp(s, steps_w, wall_w))

    out: dict[str, list[float]] = {"env_steps": [], "wall_s": [], "success_rate": [], "return": []}
    for rec in evals:
        out["env_steps"].append(float(rec["env_steps"]))
        # a DAgger log (attend_jax.agents.dagger) writes its wall time into each evaluation record
        out["wall_s"].append(float(rec["wall_s"]) if "wall_s" in rec else wall_at(rec["env_steps"]))
        out["success_rate"].append(float(rec["eval/success_rate"]))
        out["return"].append(float(rec["eval/return"]))
    sp = run / "train_summary.json"
    if sp.is_file():
        s = json.loads(sp.read_text())
        ev = s.get("eval") or {}
        if "return" in ev and (not out["env_steps"] or out["env_steps"][-1] < s["env_steps"]):
            out["env_steps"].append(float(s["env_steps"]))
            out["wall_s"].append(max(wall_at(s["env_steps"]), float(s.get("wall_s", 0.0))))
            out["success_rate"].append(float(ev["success_rate"]))
            out["return"].append(float(ev["return"]))
    return out


def time_to_success(curve: dict[str, list[float]], threshold: float) -> float | None:
    """Wall time [s] of the first in-training evaluation whose success rate reached ``threshold`` (a curve of
    :func:`read_curves`), or None if none did."""
    for wall, rate in zip(curve["wall_s"], curve["success_rate"], strict=True):
        if rate >= threshold:
            return wall
    return None


def plot_curves(curves: dict[str, dict[str, list[float]]], path: str | Path, title: str) -> Path:
    """2 x 2 PNG: eval success rate (top) and eval return (bottom) against env steps (left) and wall time
    (right), one line per row label in ``curves``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from attend_jax.eval.plots import save_figure

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharey="row")
    for label, c in curves.items():
        for col, xkey in enumerate(("env_steps", "wall_s")):
            for row, ykey in enumerate(("success_rate", "return")):
                axes[row, col].plot(c[xkey], c[ykey], marker="o", ms=3, label=label)
    for col, xl in enumerate(("env steps", "wall time [s]")):
        axes[1, col].set_xlabel(xl)
    axes[0, 0].set_ylabel("eval success rate")
    axes[0, 0].set_ylim(-0.03, 1.03)
    axes[1, 0].set_ylabel("eval return (mean)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 1].legend(fontsize=8, loc="best")
    fig.suptitle(title + "\n(in-training evaluation on env2, from each run's log.jsonl)", fontsize=10)
    return save_figure(fig, path, dpi=120)
