"""Dataset generator: exact counts, calibrated Table I accuracies, evidence and continuity of the episodes."""

from __future__ import annotations

import numpy as np
import pytest

from attend_jax.classify import cascade_np as classify_np
from attend_jax.classify import dataset as cd
from attend_jax.classify.report import cascade_accuracy


@pytest.fixture(scope="module")
def ds():
    return cd.make_dataset(0)


def test_exact_counts(ds):
    assert ds.counts() == cd.PAPER_COUNTS
    assert int(ds.mask.sum()) == 48087


def test_calibrated_table_one(ds):
    acc = cascade_accuracy(ds)
    for k, v in cd.PAPER_ACCURACY.items():
        assert abs(acc[k] - v) <= 3.0, (k, acc[k], v)


def test_evidence_matches_cascade_on_detections(ds):
    e = (3, slice(0, 200))
    ev = classify_np.cascade_evidence(ds.user_pos[e], ds.user_vel[e], ds.user_height[e], ds.user_yaw[e],
                                      ds.others_pos[e], ds.others_yaw[e], ds.others_valid[e])
    np.testing.assert_array_equal(ev & ds.mask[e][:, None], ds.evidence[e])


def test_sequences_are_continuous():
    seq = cd.make_sequences(0)
    step = np.linalg.norm(np.diff(seq.pos[:, :, 0], axis=1), axis=-1)[seq.mask[:, 1:]]
    assert step.max() < 0.25  # <= 1.5 m/s * 0.1 s plus sway: no teleports inside an episode
