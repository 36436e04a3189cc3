"""Write policy.onnx next to every exported policy (policy.json + policy.npz) under DIR.

    python scripts/export_onnx.py runs/policies          # DIR/walk/policy.onnx, DIR/stand/policy.onnx, ...
    python scripts/export_onnx.py runs/policies --check  # also compare onnxruntime with the numpy actor

Needs the ``onnx`` package (and ``onnxruntime`` for --check); no JAX.
"""

from __future__ import annotations

import argparse
import json
import sys

from attend_jax.policy_io.onnx import check_against_numpy, export_tree  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="folder holding policy.json files (itself or in sub-folders)")
    ap.add_argument("--check", action="store_true", help="compare onnxruntime with the numpy actor (64 random obs)")
    args = ap.parse_args()
    try:
        paths = export_tree(args.dir)
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    for p in paths:
        line: dict[str, object] = {"onnx": str(p)}
        if args.check:
            line["max_abs_diff"] = check_against_numpy(p.parent)
        print(json.dumps(line))


if __name__ == "__main__":
    main()
