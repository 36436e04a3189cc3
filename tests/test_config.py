"""Config loading: declarative bounds, the nearest-key hint, packaged configs by name, and the defaults the
packaged ``base.yaml`` states (oracle: the values written in the YAML file, read with plain PyYAML)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from attend_jax.config import ConfigError, load_config
from attend_jax.paths import CONFIG_DIR, resolve_config, resolve_world


@pytest.mark.parametrize(("override", "message"), [
    ("train.gamma=1.5", "train.gamma: must be >= 0.0 and < 1.0, got 1.5"),
    ("train.gamma=-0.1", "train.gamma: must be >= 0.0 and < 1.0, got -0.1"),
    ("train.tau=0.0", "train.tau: must be > 0.0 and <= 1.0, got 0.0"),
    ("train.tau=1.5", "train.tau: must be > 0.0 and <= 1.0, got 1.5"),
    ("train.actor_lr=0.0", "train.actor_lr: must be > 0.0, got 0.0"),
    ("train.critic_lr=-1.0e-3", "train.critic_lr: must be > 0.0, got -0.001"),
    ("obs.resolution=13", "obs.resolution: must be >= 20 and <= 200, got 13"),
    ("obs.resolution=400", "obs.resolution: must be >= 20 and <= 200, got 400"),
    ("env.dt=0.0", "env.dt: must be > 0.0, got 0.0"),
    ("eval.first_case=10", "eval.first_case: must be >= 10000, got 10"),
])
def test_out_of_bounds_values_are_one_line_errors_naming_the_key(override: str, message: str) -> None:
    with pytest.raises(ConfigError) as e:
        load_config("configs/walk.yaml", [override])
    assert str(e.value) == f"configs/walk.yaml:{message}"
    assert "\n" not in str(e.value)


def test_bounds_admit_their_edges() -> None:
    cfg = load_config("configs/walk.yaml", ["train.gamma=0.0", "train.tau=1.0", "obs.resolution=20"])
    assert (cfg.train.gamma, cfg.train.tau, cfg.obs.resolution) == (0.0, 1.0, 20)


@pytest.mark.parametrize(("override", "hint"), [
    ("train.gama=0.9", "train.gama: unknown key (did you mean 'train.gamma'?)"),
    ("obs.resolutoin=50", "obs.resolutoin: unknown key (did you mean 'obs.resolution'?)"),
    ("people.target_speed_maxx=1.0", "did you mean 'people.target_speed_max'?"),
])
def test_unknown_key_suggests_the_nearest(override: str, hint: str) -> None:
    with pytest.raises(ConfigError, match=hint.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")
                       .replace("?", r"\?")):
        load_config("configs/walk.yaml", [override])


def test_unknown_key_without_a_near_one_lists_the_known() -> None:
    with pytest.raises(ConfigError, match=r"train\.zzz: unknown key \(known: .*gamma"):
        load_config(None, ["train.zzz=1"])


def test_packaged_configs_and_worlds_resolve_by_name_from_any_directory(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # nothing named configs/ here
    assert resolve_config("walk") == CONFIG_DIR / "walk.yaml"
    assert resolve_config("configs/talk.yaml") == CONFIG_DIR / "talk.yaml"
    assert resolve_world("env2") == CONFIG_DIR / "worlds" / "env2.yaml"
    assert resolve_world("configs/worlds/env1.yaml") == CONFIG_DIR / "worlds" / "env1.yaml"
    assert load_config("sit").env.user_state == "sit"
    local = tmp_path / "mine.yaml"  # a path of the user's own still wins
    local.write_text(f"base: {CONFIG_DIR / 'base.yaml'}\nenv: {{user_state: talk}}\n")
    assert load_config(str(local)).env.user_state == "talk"
    with pytest.raises(ConfigError, match="nope.yaml: config file not found"):
        load_config("nope.yaml")


def test_base_yaml_states_the_defaults() -> None:
    """Every value written in the packaged base.yaml equals the dataclass default it documents, so the file
    and the code (and docs/MODEL.md, checked in tests/test_docs.py) cannot drift apart."""
    written = yaml.safe_load(Path(CONFIG_DIR / "base.yaml").read_text())
    defaults = load_config(None)
    for section, fields in written.items():
        for key, value in fields.items():
            assert getattr(getattr(defaults, section), key) == value, f"{section}.{key}"
