"""The 500-case evaluation protocol (paper Sec. V) for an exported policy or a baseline.

Thin wrapper of :func:`attend_jax.cli.evaluate.main` (installed as ``attend-evaluate``); ``--help`` lists the flags.
"""

from attend_jax.cli.evaluate import main

if __name__ == "__main__":
    main()
