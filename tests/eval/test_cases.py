"""The published case lists keep their names: a config field added after cases-v3 was published changes a
list's name only when it is set away from its default (``LATER_FIELDS``).  Oracle: the names the reports in
docs/results/protocol/ carry."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from attend_jax.config import load_config
from attend_jax.eval.cases import LATER_FIELDS, case_list_version
from attend_jax.eval.rollout import eval_config

REPORTS = Path(__file__).resolve().parents[2] / "docs" / "results" / "protocol"


@pytest.mark.parametrize(("report", "state", "world", "trials"), [
    ("walk-env2-geometric.json", "walk", "configs/worlds/env2.yaml", 500),
    ("walk-env2-dwa.json", "walk", "configs/worlds/env2.yaml", 500),
    ("sit-env2-dwa.json", "sit", "configs/worlds/env2.yaml", 100),
    ("talk-env2-dwa.json", "talk", "configs/worlds/env2.yaml", 100),
])
def test_default_case_lists_keep_the_published_names(report: str, state: str, world: str, trials: int) -> None:
    published = json.loads((REPORTS / report).read_text())["case_list_version"]
    cfg = eval_config(load_config(None, [f"env.user_state={state}"]))
    assert case_list_version(cfg, world, trials) == published


def test_a_later_field_away_from_its_default_renames_the_list() -> None:
    cfg = eval_config(load_config(None))
    base = case_list_version(cfg, "configs/worlds/env2.yaml", 500)
    for (section, key), default in LATER_FIELDS.items():
        other = {("people", "social_force"): "closed_form"}  # the one string-valued field
        value = other[(section, key)] if isinstance(default, str) else (
            (not default) if isinstance(default, bool) else default + 0.5)
        changed = eval_config(load_config(None, [f"{section}.{key}={str(value).lower()}"]))
        assert case_list_version(changed, "configs/worlds/env2.yaml", 500) != base, (section, key)
