"""Shared command-line plumbing: expected errors print one line and exit 2, never a traceback."""

from __future__ import annotations

import sys
from collections.abc import Callable


def expected_errors() -> tuple[type[BaseException], ...]:
    from attend_jax.config import ConfigError
    from attend_jax.world import WorldError

    errs: list[type[BaseException]] = [ConfigError, WorldError, FileNotFoundError]
    try:
        from attend_jax.agents.ddpg.train import TrainError

        errs.append(TrainError)
    except ImportError:
        pass
    return tuple(errs)


def run_cli(fn: Callable[[], None]) -> None:
    """Run ``fn``; a ConfigError / WorldError / TrainError / missing file prints ``error: ...`` and exits 2."""
    try:
        fn()
    except expected_errors() as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
