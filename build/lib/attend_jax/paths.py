"""Where the packaged configs and worlds live, and how a path given in a config or on the command line resolves.

The shipped configs (``walk``, ``stand``, ``sit``, ``talk``, ``combined``, ``base``, ``paper``) and worlds
(``worlds/env1.yaml`` ...) are package data under ``attend_jax/configs/``; a source checkout also has them at
``configs/`` (a link to that folder), so ``configs/walk.yaml`` works from the repository root and, after any
install, from every directory.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
CONFIG_DIR = PACKAGE_DIR / "configs"  # the packaged configs/ (base.yaml, walk.yaml, ..., worlds/)


def resolve_path(path: str | Path) -> Path:
    """A file named in a config or on the command line, in this order: an absolute path or one that exists
    relative to the working directory; ``configs/<rest>`` as the packaged ``<rest>``; a name inside the
    packaged configs (``walk.yaml``, ``worlds/env2.yaml``).  Otherwise the path as given, so that the
    caller's "not found" names what the user wrote."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p
    parts = p.parts
    if parts and parts[0] == "configs" and (CONFIG_DIR.joinpath(*parts[1:])).exists():
        return CONFIG_DIR.joinpath(*parts[1:])
    if (CONFIG_DIR / p).exists():
        return CONFIG_DIR / p
    return p


def resolve_config(name: str | Path) -> Path:
    """``--config`` values: a path (see :func:`resolve_path`) or a packaged config's name, ``walk`` for
    ``configs/walk.yaml``."""
    p = resolve_path(name)
    if p.exists() or p.suffix:
        return p
    return resolve_path(f"{name}.yaml")


def resolve_world(name: str | Path) -> Path:
    """``--world`` values: a path or a packaged world's name, ``env2`` for ``configs/worlds/env2.yaml``."""
    p = resolve_path(name)
    if p.exists() or p.suffix:
        return p
    return resolve_path(f"worlds/{name}.yaml")
