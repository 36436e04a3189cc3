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

CASE_LIST_FORMAT = "cases-v2"  # v2: the target takes the designated route


#: config sections whose fields shape an episode (hashed into the case-list version)
EPISODE_SECTIONS = ("env", "robot", "lidar", "people", "scenario", "perception")


#: (section, field) -> default of the episode fields added after cases-v2 (hashed only when not default)
LATER_FIELDS = {("robot", "acc_v_max"): 0.0, ("robot", "acc_w_max"): 0.0, ("perception", "tracker"): "ema",
                ("perception", "accel_std"): 1.0, ("perception", "init_vel_std"): 1.0, ("env", "lost_window_m"): 2.5,
                ("people", "backward_max_mps"): None, ("people", "target_backward_max_mps"): None,
                ("people", "target_speed_min"): 0.3, ("people", "target_speed_max"): None}


def case_list_version(cfg: Config, world_path: str | Path, trials: int) -> str:
    """``cases-v2-<scenario>-n<trials>-<10 hex>``: the hash covers the world file's bytes, the scenario, the
    number of trials and the config sections in :data:`EPISODE_SECTIONS` (``env`` without its world paths)."""
    d = asdict(cfg)
    fields = {s: d[s] for s in EPISODE_SECTIONS}
    fields["env"] = {k: v for k, v in fields["env"].items() if k not in ("world", "test_world")}
    # fields added after cases-v2 was published count only when set away from their defaults, so the
    # existing case lists keep their names
    for (sec, key), default in LATER_FIELDS.items():
        if fields[sec].get(key) == default:
            fields[sec].pop(key, None)
    h = hashlib.sha256()
    h.update(CASE_LIST_FORMAT.encode())
    h.update(resolve_world(str(world_path)).read_bytes())
    h.update(json.dumps({"trials": int(trials), "config": fields}, sort_keys=True).encode())
    return f"{CASE_LIST_FORMAT}-{cfg.env.user_state}-n{int(trials)}-{h.hexdigest()[:10]}"
