"""Plots of protocol reports (``scripts/evaluate.py --json`` output): outcome bars per method."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

OUTCOME_BARS = ("goal", "collision", "lost")
_COLOURS = {"goal": "#2b8a3e", "collision": "#c92a2a", "lost": "#868e96"}


def save_figure(fig: plt.Figure, path: str | Path, dpi: int = 130) -> Path:
    """``tight_layout`` the figure, write it to ``path`` (parents created) and close it; returns the path."""
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def outcome_fractions(reports: dict[str, dict[str, Any]]) -> np.ndarray:
    """(methods, 3) fractions of trials with goal / collision / lost, in the order of ``reports``.

    Collision and lost can overlap in a step (the protocol counts both), so a row may sum to more than 1."""
    rows = []
    for name, r in reports.items():
        n = r.get("trials")
        if not n:
            raise ValueError(f"report {name!r}: no 'trials' count")
        rows.append([r[k] / n for k in OUTCOME_BARS])
    return np.asarray(rows, np.float64)


def plot_outcome_bars(reports: dict[str, dict[str, Any]], path: str | Path, title: str = "") -> np.ndarray:
    """Grouped bars of goal / collision / lost [% of trials] per method; returns the fractions plotted."""
    frac = outcome_fractions(reports)
    names = list(reports)
    x = np.arange(len(names))
    w = 0.27
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(names) + 2.0), 4.0))
    for j, k in enumerate(OUTCOME_BARS):
        bars = ax.bar(x + (j - 1) * w, 100 * frac[:, j], w, label=k, color=_COLOURS[k])
        ax.bar_label(bars, fmt="%.0f", fontsize=7, padding=1)
    ax.set_xticks(x, names, rotation=25, ha="right", fontsize=8)
    ax.set_ylabel("% of trials")
    ax.set_ylim(0, 118)
    ax.legend(ncol=3, fontsize=8, loc="upper left")
    trials = {r["trials"] for r in reports.values()}
    versions = {r.get("case_list_version", "?") for r in reports.values()}
    ax.set_title(title or f"{'/'.join(map(str, sorted(trials)))} trials, {', '.join(sorted(versions))}", fontsize=9)
    save_figure(fig, path)
    return frac
