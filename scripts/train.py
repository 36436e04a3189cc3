"""Train one user state's DDPG policy.

Thin wrapper of :func:`attend_jax.cli.train.main` (installed as ``attend-train``); ``--help`` lists the flags.
"""

from attend_jax.cli.train import main

if __name__ == "__main__":
    main()
