"""Imitate the privileged DWA attendant from the observation alone (DAgger), exported like a DDPG actor.

Thin wrapper of :func:`attend_jax.cli.dagger.main` (installed as ``attend-dagger``); ``--help`` lists the flags.
"""

from attend_jax.cli.dagger import main

if __name__ == "__main__":
    main()
