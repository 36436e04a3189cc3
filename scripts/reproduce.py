"""Regenerate the paper's Table I, III or IV next to the paper's numbers.

Thin wrapper of :func:`attend_jax.cli.reproduce.main` (installed as ``attend-reproduce``); ``--help`` lists the flags.
"""

from attend_jax.cli.reproduce import main

if __name__ == "__main__":
    main()
