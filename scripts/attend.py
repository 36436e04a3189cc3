"""Fig. 16 end to end: the simulator with the numpy robot runtime (classifier + per-state policies) in the loop.

Thin wrapper of :func:`attend_jax.cli.run.main` (installed as ``attend-run``); ``--help`` lists the flags.
"""

from attend_jax.cli.run import main

if __name__ == "__main__":
    main()
