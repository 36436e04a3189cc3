"""Fetch the real ETH / UCY pedestrian data into DIR/<scene>/obsmat.txt + groups.txt (docs/DATA.md).

Thin wrapper of :func:`attend_jax.cli.data.main` (installed as ``attend-data``); ``--help`` lists the flags.

    python scripts/fetch_data.py ethucy --dest DIR [--scenes ...] [--force]
"""

from attend_jax.cli.data import main

if __name__ == "__main__":
    main()
