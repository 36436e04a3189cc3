"""Hand-written DDPG in Flax: ``networks`` (actor/critic), ``losses``, ``replay``, ``train``."""
