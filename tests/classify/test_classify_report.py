"""Classification report: switch latency, settle latency, flicker and confusion against a hand-counted case."""

from __future__ import annotations

import numpy as np
import pytest

from attend_jax.classify.report import classification_report


def test_metrics_hand_counted():
    label = np.array([[0, 0, 0, 1, 1, 1, 1, 1, 1, 1]])
    pred = np.array([[0, 0, 0, 0, 1, 3, 1, 1, 1, 1]])
    mask = np.ones_like(label, bool)
    r = classification_report(pred, label, mask, dt=0.1)
    assert r["switch_latency_s"] == pytest.approx(0.1)  # change at 3, first STANDING at 4
    # switches: 3->4 (0->1, explained), 4->5 (1->3 spurious), 5->6 (3->1 spurious): 2 per 1 s = 120/min
    assert r["flicker_per_min"] == pytest.approx(120.0)
    assert r["settle_latency_s"] == pytest.approx(0.3)  # run of 5 frames of STANDING starts at frame 6
    assert r["confusion"][1][3] == 1 and r["accuracy"]["walking"] == 100.0
