"""Outcome bars (goal / collision / lost per method) from protocol reports.

    python scripts/plot_outcomes.py --report geometric=docs/results/walk_protocol/geometric.json \
        --report dwa=docs/results/walk_protocol/dwa.json --out docs/figures/outcomes_walk.png

Each report is the JSON that ``scripts/evaluate.py --json`` prints.  Bad input (a missing file, a report
without counts) prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import json

from attend_jax.cli.common import labelled_files, run_cli  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--report", action="append", required=True, metavar="LABEL=FILE")
    ap.add_argument("--out", required=True, help="PNG path")
    ap.add_argument("--title", default="")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.config import ConfigError
        from attend_jax.eval.plots import plot_outcome_bars

        reports = {label: json.loads(p.read_text()) for label, p in labelled_files(args.report, "--report").items()}
        try:
            frac = plot_outcome_bars(reports, args.out, args.title)
        except ValueError as e:  # a report without the counts
            raise ConfigError(str(e)) from None
        print(json.dumps({k: [round(float(v), 4) for v in row] for k, row in zip(reports, frac, strict=True)}))

    run_cli(go)


if __name__ == "__main__":
    main()
