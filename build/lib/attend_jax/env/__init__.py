"""The functional environment (one auto-reset) and its brax ``Env`` adapter."""
