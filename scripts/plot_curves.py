"""Training curves of finished or running runs: in-training evaluation success and return against env steps
and wall time (issue 4's time to train), as a PNG, and the figures as JSON on stdout.

    python scripts/plot_curves.py --run walk=runs/repro/runs/ldm-n50 --run stand=runs/tt_stand \
        --out docs/figures/time_to_train.png [--threshold 0.9] [--title TEXT]

Each run is a ``scripts/train.py`` output folder (its ``log.jsonl``; wall time is reconstructed from the
logged env-steps/s, see ``attend_jax.eval.reproduce``).  The JSON gives per run the evaluations (env steps, wall s,
success rate), the best success rate and the wall time at which the success rate first reached
``--threshold`` (null if it never did).  Bad input (a folder without log.jsonl, a malformed --run) prints one
line and exits with status 2.
"""

from __future__ import annotations

import argparse
import json

from attend_jax.cli.common import labelled_files, run_cli  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=DIR")
    ap.add_argument("--out", required=True, help="PNG path")
    ap.add_argument("--threshold", type=float, default=0.9, help="success rate whose first wall time is reported")
    ap.add_argument("--title", default="in-training evaluation (test world)")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.eval.curves import plot_curves, read_curves, time_to_success

        curves = {label: read_curves(p) for label, p in labelled_files(args.run, "--run", "log.jsonl").items()}
        plot_curves(curves, args.out, args.title)
        out = {label: {"evals": [{"env_steps": s, "wall_s": round(w, 1), "success_rate": r}
                                 for s, w, r in zip(c["env_steps"], c["wall_s"],
                                                                c["success_rate"], strict=True)],
                       "best_success_rate": max(c["success_rate"], default=None),
                       f"wall_s_to_{args.threshold:g}": time_to_success(c, args.threshold)}
               for label, c in curves.items()}
        print(json.dumps({"threshold": args.threshold, "png": args.out, "runs": out}, indent=1))

    run_cli(go)


if __name__ == "__main__":
    main()
