"""Protocol case lists: which episodes a protocol run plays and the name that pins them.

Case ``i`` resets with ``jax.random.key(i)``; a case list is named by :func:`case_list_version`, a hash of
everything that shapes its episodes (see :mod:`attend_jax.eval.protocol`)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

from attend_jax.config import Config
from attend_jax.paths import resolve_world

#: v3: the modelling defaults of docs/MODEL.md v2 (the user's speed clip, no backward push, per-event end
#: penalty, 90 s / 180 s limits); every field of the episode sections is hashed
CASE_LIST_FORMAT = "cases-v3"

#: config sections whose fields shape an episode (hashed into the case-list version)
EPISODE_SECTIONS = ("env", "robot", "lidar", "people", "scenario", "perception")

#: the tag of the adaptive run's case lists (``cases-v3-adaptive-<scenario>-...``, :mod:`attend_jax.eval.adaptive`):
#: the same episodes as the scenario's list, driven by a policy set through the robot's classifier, with the
#: classification and switch-delay metrics of that module (a change of those definitions needs a new tag)
ADAPTIVE_TAG = "adaptive"

#: (section, field) -> default of the episode fields added after cases-v3 was published: hashed only when set
#: away from the default, so the published case lists keep their names
LATER_FIELDS: dict[tuple[str, str], object] = {
    ("robot", "safety_layer"): False,  # the runtime's safety layer in the env step
    ("robot", "safety_margin_m"): 0.10,
    ("robot", "safety_acc_v_max"): 1.0,
    ("robot", "safety_acc_w_max"): 3.141592653589793,
    ("people", "social_force"): "autodiff",  # its closed form
}


def case_list_version(cfg: Config, world_path: str | Path, trials: int, tag: str = "", extra: bytes = b"") -> str:
    """``cases-v3[-<tag>]-<scenario>-n<trials>-<10 hex>``: the hash covers the world file's bytes, the scenario,
    the number of trials, the config sections in :data:`EPISODE_SECTIONS` (``env`` without its world paths) and
    ``extra`` (e.g. the bytes of a replayed crowd).  ``tag`` names a special list (``fast-users``)."""
    d = asdict(cfg)
    fields = {s: d[s] for s in EPISODE_SECTIONS}
    fields["env"] = {k: v for k, v in fields["env"].items() if k not in ("world", "test_world")}
    for (sec, key), default in LATER_FIELDS.items():
        if fields[sec].get(key, default) == default:
            fields[sec].pop(key, None)
    h = hashlib.sha256()
    h.update(CASE_LIST_FORMAT.encode())
    h.update(resolve_world(str(world_path)).read_bytes())
    h.update(json.dumps({"trials": int(trials), "config": fields, "tag": tag}, sort_keys=True).encode())
    h.update(extra)
    name = f"{CASE_LIST_FORMAT}-{tag}" if tag else CASE_LIST_FORMAT
    return f"{name}-{cfg.env.user_state}-n{int(trials)}-{h.hexdigest()[:10]}"
