"""Shared command-line plumbing: expected errors print one line and exit 2, never a traceback."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: (module, class) of the expected errors beside ConfigError and FileNotFoundError; a class counts only when its
#: module was imported (an error of a module never loaded cannot have been raised), so reporting an error
#: never imports JAX
_EXPECTED = (("attend_jax.sim.world", "WorldError"), ("attend_jax.agents.ddpg.train", "TrainError"),
             ("attend_jax.data.download", "DataError"), ("attend_jax.reward.prior", "PriorError"))


def expected_errors() -> tuple[type[BaseException], ...]:
    from attend_jax.config_schema import ConfigError

    errs: list[type[BaseException]] = [ConfigError, FileNotFoundError]
    for mod, name in _EXPECTED:
        cls = getattr(sys.modules.get(mod), name, None)
        if isinstance(cls, type) and issubclass(cls, BaseException):
            errs.append(cls)
    return tuple(errs)


#: where the commands keep JAX's persistent compilation cache (``$ATTEND_JAX_CACHE``, "0" = off): a program
#: compiled once is read back from disk by later runs (a protocol program: ~20-35 s -> a few s)
DEFAULT_CACHE = Path.home() / ".cache" / "attend_jax" / "jax"


def use_compilation_cache() -> None:
    """Point JAX's persistent compilation cache at :data:`DEFAULT_CACHE` (or ``$ATTEND_JAX_CACHE``) through the
    environment, before JAX is imported; an explicit ``$JAX_COMPILATION_CACHE_DIR`` wins.  Imports nothing."""
    import os

    where = os.environ.get("ATTEND_JAX_CACHE", str(DEFAULT_CACHE))
    if where == "0":
        return
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", where)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1.0")


def run_cli(fn: Callable[[], None]) -> None:
    """Run ``fn``; a ConfigError / WorldError / TrainError / missing file prints ``error: ...`` and exits 2.
    Programs compile through the persistent cache (:func:`use_compilation_cache`)."""
    use_compilation_cache()
    try:
        fn()
    except expected_errors() as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)


def add_protocol_args(ap: Any, trials: int) -> None:
    """The protocol-case flags that scripts/evaluate.py and scripts/action_gap.py share: ``--world``,
    ``--trials`` (default ``trials``), ``--config``, ``--scenario``, ``--set`` and ``--max-steps``."""
    ap.add_argument("--world", default=None, help="world file (default: the config's env.test_world)")
    ap.add_argument("--trials", type=int, default=trials)
    ap.add_argument("--config", default=None)
    ap.add_argument("--scenario", default=None, choices=["walk", "stand", "sit", "talk", "combined"])
    ap.add_argument("--set", action="append", default=[], metavar="section.key=value")
    ap.add_argument("--max-steps", type=int, default=None, help="cut episodes short (tests; default: time limit)")


def labelled_files(items: list[str], flag: str, need: str | None = None) -> dict[str, Path]:
    """``LABEL=PATH`` arguments of a repeatable ``flag`` as {label: path}.  ``need``: a file that must exist
    (``None``: the path itself, else that name inside it).  A malformed item raises ConfigError, a missing
    file FileNotFoundError, both naming the flag (one line via :func:`run_cli`)."""
    from attend_jax.config import ConfigError

    out: dict[str, Path] = {}
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label:
            raise ConfigError(f"{flag} {item!r}: expected LABEL={'FILE' if need is None else 'DIR'}")
        p = Path(path)
        if need is None and not p.is_file():
            raise FileNotFoundError(f"{flag} {label}: no file {p}")
        if need is not None and not (p / need).is_file():
            raise FileNotFoundError(f"{flag} {label}: no {need} in {path}")
        out[label] = p
    return out
