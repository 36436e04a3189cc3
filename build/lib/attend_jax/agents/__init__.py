"""Learning agents.  ``ddpg`` is the hand-written DDPG (with optional TD3 switches)."""
