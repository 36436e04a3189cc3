"""Companion prior: default lobes, file round trip and errors, ETH/UCY fit on the real data."""

import math
from pathlib import Path

import numpy as np
import pytest

from attend_jax.reward.prior import (
    PriorError,
    default_prior,
    distrib,
    fit_mirrored_lobes,
    load_eth_ucy_dyads,
    load_prior,
    save_prior,
)

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "eth_ucy"


def test_default_prior_values():
    p = default_prior()
    assert float(distrib(-0.2, 0.7, p)) == pytest.approx(1.0, abs=1e-5)
    assert float(distrib(-0.2, -0.7, p)) == pytest.approx(1.0, abs=1e-5)
    # one sigma off in y: exp(-0.5) (the mirrored lobe adds exp(-0.5 * (1.2/0.2)^2) = 1.5e-8)
    assert float(distrib(-0.2, 0.5, p)) == pytest.approx(math.exp(-0.5), abs=1e-5)
    assert float(distrib(0.0, 0.0, p)) == pytest.approx(
        2 * math.exp(-0.5 * ((0.2 / 0.25) ** 2 + (0.7 / 0.2) ** 2)), abs=1e-6)
    g = np.asarray(distrib(np.linspace(-1, 1, 41)[:, None], np.linspace(-1, 1, 41)[None, :], p))
    assert g.max() <= 1.0 and g.min() >= 0.0


def test_round_trip(tmp_path):
    p = default_prior()
    save_prior(p, tmp_path / "p.yaml", {"note": "test"})
    q = load_prior(tmp_path / "p.yaml")
    for k in ("mu_x", "mu_y", "sigma_x", "sigma_y", "weight", "scale"):
        np.testing.assert_allclose(np.asarray(getattr(q, k)), np.asarray(getattr(p, k)), rtol=1e-6)


@pytest.mark.parametrize(
    "text,msg",
    [("lobes: []", "lobes: expected a non-empty list"),
     ("lobes:\n- {mu_x: 0.0, mu_y: 0.7, sigma_x: 0.0, sigma_y: 0.2, weight: 1.0}", r"lobes\[0\].sigma_x: must be > 0"),
     ("lobes:\n- {mu_x: 0.0, mu_y: 0.7, sigma_x: 0.3, weight: 1.0}", r"lobes\[0\].sigma_y: missing"),
     ("lobes:\n- {mu_x: a, mu_y: 0.7, sigma_x: 0.3, sigma_y: 0.2, weight: 1.0}", r"lobes\[0\].mu_x: expected a finite"),
     ("lobes:\n- {mu_x: 0.0, mu_y: 0.7, sigma_x: 0.3, sigma_y: 0.2, weight: 1.0, z: 1.0}", r"lobes\[0\].z: unknown key"),
     ("colour: red", "colour: unknown key"), ("[", "not valid YAML")],
)
def test_load_errors_name_file_and_key(tmp_path, text, msg):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(PriorError, match=msg) as e:
        load_prior(f)
    assert str(f) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(PriorError, match="not found"):
        load_prior(tmp_path / "missing.yaml")


def test_fit_recovers_synthetic_lobes():
    rng = np.random.default_rng(0)
    side = rng.choice([-1.0, 1.0], 4000)
    x = rng.normal(-0.1, 0.3, 4000)
    y = side * rng.normal(0.75, 0.15, 4000)
    p = fit_mirrored_lobes(x, y)
    assert float(p.mu_x[0]) == pytest.approx(-0.1, abs=0.02)
    assert abs(float(p.mu_y[0])) == pytest.approx(0.75, abs=0.02) and float(p.mu_y[0]) == -float(p.mu_y[1])
    assert float(p.sigma_x[0]) == pytest.approx(0.3, abs=0.02)
    assert float(p.sigma_y[0]) == pytest.approx(0.15, abs=0.02)


def test_eth_ucy_dyads_side_by_side():
    if not DATA.is_dir():
        pytest.skip(f"ETH/UCY data not found at {DATA}")
    off = load_eth_ucy_dyads(DATA)
    assert off["x"].size > 1000
    d = np.hypot(off["x"], off["y"])
    # walking dyads keep roughly 0.5-1.0 m lateral spacing, mostly beside rather than ahead
    assert 0.5 < np.median(d) < 1.0
    assert np.median(np.abs(off["y"])) > 2 * np.median(np.abs(off["x"]))
    p = fit_mirrored_lobes(off["x"], off["y"])
    assert 0.5 < float(p.mu_y[0]) < 0.9
