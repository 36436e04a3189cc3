"""The user-state enum (paper Sec. III-A).  Pure Python: shared by the JAX code and the numpy runtime."""

from __future__ import annotations

import enum


class UserState(enum.IntEnum):
    WALKING = 0
    STANDING = 1
    SITTING = 2
    TALKING = 3


#: config name of each state's policy / reward set (``env.user_state`` and ``configs/<name>.yaml``)
STATE_NAMES: dict[UserState, str] = {
    UserState.WALKING: "walk",
    UserState.STANDING: "stand",
    UserState.SITTING: "sit",
    UserState.TALKING: "talk",
}
NAME_TO_STATE: dict[str, UserState] = {v: k for k, v in STATE_NAMES.items()}
