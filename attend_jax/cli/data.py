"""Fetch real pedestrian data (installed as ``attend-data``; ``scripts/fetch_data.py`` is a thin wrapper).

    attend-data ethucy --dest DIR [--scenes seq_eth seq_hotel zara01 zara02] [--force]
                       [--downloads DIR] [--no-verify] [--timeout S]
    attend-data ethucy --list

Downloads the public ETH (EWAP) and UCY (Crowds-by-Example) files and writes DIR/<scene>/obsmat.txt and
groups.txt, the layout that ``--data DIR`` of scripts/fit_companion_prior.py and scripts/eval_classifier.py
reads (docs/DATA.md).  Progress goes to stderr, a JSON {scene: "written" | "kept"} to stdout.  An existing
scene folder is kept unless --force.  --list prints every URL with its source and credit and downloads
nothing.
"""

from __future__ import annotations

import argparse
import json
import sys

from attend_jax.cli.common import run_cli


def main(argv: list[str] | None = None) -> None:
    from attend_jax.data import download, sources

    ap = argparse.ArgumentParser(prog="attend-data", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="dataset", required=True)
    eth = sub.add_parser("ethucy", help="the ETH and UCY pedestrian trajectories (4 scenes)")
    eth.add_argument("--dest", default=None, help="folder to write, one sub-folder per scene (required)")
    eth.add_argument("--scenes", nargs="+", default=None, choices=list(sources.CATALOGUE),
                     help="scenes to fetch (default: all)")
    eth.add_argument("--force", action="store_true", help="replace scene folders that already exist")
    eth.add_argument("--downloads", default=None,
                     help="keep the downloaded files here and reuse those already there (default: a "
                          "temporary folder, deleted afterwards); put hand-downloaded files here to install "
                          "offline")
    eth.add_argument("--no-verify", action="store_true", help="accept files whose SHA-256 differs from the "
                                                               "expected one")
    eth.add_argument("--timeout", type=float, default=60.0,
                     help="s, network timeout of each read (default 60)")
    eth.add_argument("--list", action="store_true", help="print the files fetched, their sources and credits")
    args = ap.parse_args(argv)
    if args.list:
        for row in sources.describe():
            print(json.dumps(row))
        return
    if args.dest is None:
        eth.error("--dest DIR is required (the folder to write the scenes into)")
    if not args.timeout > 0:
        eth.error(f"--timeout {args.timeout}: must be > 0 s")

    def go() -> None:
        # a DataError is one of run_cli's expected errors: one line, exit 2
        status = download.install(args.dest, args.scenes, force=args.force, downloads=args.downloads,
                                  verify=not args.no_verify, timeout_s=args.timeout,
                                  log=lambda line: print(line, file=sys.stderr))
        print(json.dumps(status))

    run_cli(go)


if __name__ == "__main__":
    main()
