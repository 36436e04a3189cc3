"""Train seeds x a hyperparameter grid (one vmapped program, or Ray Tune trials with --backend ray) and write a
results table.

Thin wrapper of :func:`attend_jax.cli.sweep.main` (installed as ``attend-sweep``); ``--help`` lists the flags.
"""

import sys

from attend_jax.cli.sweep import main

if __name__ == "__main__":
    sys.exit(main())
