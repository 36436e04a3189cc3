"""Table I reproduction: the paper's cascade vs the HMM filter on the synthetic lab dataset.

Usage: python scripts/eval_classifier.py [--json] [--fit] [--calibrate] [--data DIR]
  --json       print the full report as JSON
  --fit        refit the HMM emission table on the calibrated set and print it
  --calibrate  rerun the dataset calibration grid search (about 30 s) and print the best knobs
  --data DIR   the ETH/UCY folder of the real-track check (DIR/<scene>/obsmat.txt, written by
               `attend-data ethucy --dest DIR`); default ../shared/data/eth_ucy beside the repository,
               and the check is skipped when that is absent
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from attend_jax.classify import report as cr
from attend_jax.cli.common import run_cli


def _table(name: str, rep: dict, paper: dict | None) -> str:
    lines = [f"{name}", f"{'state':<10}{'# data':>8}{'# correct':>11}{'acc %':>8}{'paper %':>9}"
                          f"{'prec %':>8}{'F1 %':>7}"]
    for s in ("standing", "sitting", "walking", "talking", "total"):
        pp = f"{paper[s]:9.1f}" if paper else f"{'':>9}"
        pr = f"{rep['precision'][s]:8.1f}{rep['f1'][s]:7.1f}" if s != "total" else ""
        lines.append(f"{s:<10}{rep['n_data'][s]:8d}{rep['n_correct'][s]:11d}{rep['accuracy'][s]:8.1f}{pp}{pr}")
    lines.append(f"macro-F1 {rep['macro_f1']:.3f}  switch latency {rep['switch_latency_s']:.2f} s  settle latency "
                 f"{rep['settle_latency_s']:.2f} s  flicker {rep['flicker_per_min']:.1f}/min  "
                 f"(changes {rep['true_changes']}, missed {rep['missed_changes']})")
    lines.append("confusion (rows true W,S,Sit,T; cols predicted): " + str(rep["confusion"]))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--data", default=None, metavar="DIR", help="ETH/UCY folder (default: ../shared/data/eth_ucy)")
    args = ap.parse_args(argv)
    run_cli(lambda: _run(args))


def _run(args: argparse.Namespace) -> None:
    if args.calibrate:
        knobs, acc, scored = cr.calibrate()
        best = {k: getattr(knobs, k) for k in cr.CALIBRATION_GRID}
        print(json.dumps({"best": best, "accuracy": acc, "score_pp": min(s for _, s in scored)}, indent=1))
        return
    if args.data is not None:
        from attend_jax.data import ethucy

        ethucy.find_root(args.data)  # a --data folder without scenes fails before the 13-28 s report
    rep = cr.evaluate(fit=args.fit, eth_root=args.data)
    if args.json:
        print(json.dumps(rep, indent=1, default=float))
        return
    if args.fit:
        print("fitted p_bits:", np.round(np.asarray(rep["settings"]["hmm_p_bits"]), 4).tolist())
    paper = rep["paper"]["accuracy"]
    print(_table("calibrated set: cascade (paper rules)", rep["cascade"], paper))
    print(_table("calibrated set: HMM filter", rep["temporal"], paper))
    print(_table("held-out (seed 1, worse detector): cascade", rep["heldout"]["cascade"], None))
    print(_table("held-out (seed 1, worse detector): HMM filter", rep["heldout"]["temporal"], None))
    print("ETH/UCY:", json.dumps(rep["ethucy"]))


if __name__ == "__main__":
    main()
