"""How the classifiers score on the synthetic Table I dataset (:mod:`attend_jax.classify.dataset`).

- :func:`cascade_accuracy`: the per-class and total accuracy of the paper's cascade;
- :func:`calibrate`: the grid search over the dataset's knobs whose cascade accuracies come closest to
  Table I (the defaults of :class:`~attend_jax.classify.dataset.DatasetKnobs` are its result);
- :func:`classification_report`: Table I's columns, the confusion matrix, precision / recall / F1 and the
  switch latency and flicker of a classifier's output over the episodes;
- :func:`ethucy_check`: walking fraction and walk <-> stand flicker on the real ETH/UCY tracks;
- :func:`evaluate`: the cascade against the HMM filter on the calibrated and a held-out set, the report
  of ``scripts/eval_classifier.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from attend_jax.classify import cascade_np as classify_np
from attend_jax.classify.dataset import (
    HELDOUT_KNOBS,
    K_,
    PAPER_ACCURACY,
    PAPER_COUNTS,
    T_,
    Dataset,
    DatasetKnobs,
    S,
    Sequences,
    W,
    make_dataset,
    make_sequences,
    perceive,
)

STATE_KEYS: dict[int, str] = {S: "standing", T_: "sitting", W: "walking", K_: "talking"}
SETTLE_S = 0.5  # s, a switch has "settled" once the new output holds this long


# ---------------------------------------------------------------------------------------------------------
# the cascade's accuracy, and the calibration of the dataset's knobs against Table I
# ---------------------------------------------------------------------------------------------------------


def cascade_accuracy(ds: Dataset) -> dict[str, float]:
    """Per-class and total accuracy (percent) of the cascade on a dataset."""
    pred = classify_np.state_from_evidence(ds.evidence)
    out = {}
    for s, nm in STATE_KEYS.items():
        sel = (ds.label == s) & ds.mask
        out[nm] = 100.0 * float(np.mean(pred[sel] == s))
    out["total"] = 100.0 * float(np.mean(pred[ds.mask] == ds.label[ds.mask]))
    return out


#: the base point of :func:`calibrate`: the calibrated defaults (a frozen dataclass, safe as a default)
DEFAULT_KNOBS = DatasetKnobs()
#: the grid searched by :func:`calibrate` (knob name -> candidate values)
CALIBRATION_GRID: dict[str, tuple[float, ...]] = {
    "pos_std": (0.008, 0.009, 0.010, 0.011),
    "bystander_prob": (0.10, 0.15, 0.20, 0.25),
    "talk_converge_deg": (35.0, 40.0, 45.0, 50.0),
}


def calibrate(
    seed: int = 0, base: DatasetKnobs = DEFAULT_KNOBS, grid: dict[str, tuple[float, ...]] = CALIBRATION_GRID
) -> tuple[DatasetKnobs, dict[str, float], list[tuple[dict[str, float], float]]]:
    """Exhaustive grid search: the knobs whose cascade accuracies are closest to Table I.

    The score is the largest absolute deviation (percentage points) over the four classes and the total.
    Returns (best knobs, their accuracies, [(grid point, score)] for every point).
    """
    import itertools

    names = list(grid)
    seq_cache: dict[tuple, Sequences] = {}
    scored: list[tuple[dict[str, float], float]] = []
    best: tuple[float, DatasetKnobs, dict[str, float]] | None = None
    for values in itertools.product(*(grid[n] for n in names)):
        point = dict(zip(names, values, strict=True))
        knobs = dataclasses.replace(base, **point)
        motion_key = tuple((n, v) for n, v in point.items() if n != "pos_std")  # pos_std is detector-only
        if motion_key not in seq_cache:
            seq_cache[motion_key] = make_sequences(seed, knobs)
        acc = cascade_accuracy(perceive(seq_cache[motion_key], knobs, seed))
        score = max(abs(acc[c] - PAPER_ACCURACY[c]) for c in PAPER_ACCURACY)
        scored.append((point, score))
        if best is None or score < best[0]:
            best = (score, knobs, acc)
    assert best is not None
    return best[1], best[2], scored


# ---------------------------------------------------------------------------------------------------------
# metrics on sequences
# ---------------------------------------------------------------------------------------------------------


def _switch_stats(pred: np.ndarray, label: np.ndarray, mask: np.ndarray, dt: float) -> dict[str, float]:
    """Switch latency and flicker over episodes (rows).

    - ``switch_latency_s``: mean over true state changes of the time from the change to the first frame
      (before the next true change) at which the classifier outputs the new state; a change never
      matched counts the whole segment (censored).
    - ``settle_latency_s``: the same, to the first frame that starts a run of >= ``SETTLE_S`` of the new
      state (or runs to the segment end).
    - ``flicker_per_min``: output switches not explained by a true change, per minute of data.  A switch
      is explained when it is the first switch into the new true state after that change (and before
      the next one); every other output change is spurious.
    """
    hold = max(1, int(round(SETTLE_S / dt)))
    lat, settle = [], []
    spurious, total_frames, n_missed = 0, 0, 0
    for e in range(pred.shape[0]):
        n = int(mask[e].sum())
        p, y = pred[e, :n], label[e, :n]
        total_frames += n
        changes = np.nonzero(y[1:] != y[:-1])[0] + 1
        bounds = np.append(changes, n)
        explained = set()
        for c, end in zip(changes, bounds[1:], strict=True):
            hit = np.nonzero(p[c:end] == y[c])[0]
            if len(hit) == 0:
                lat.append((end - c) * dt)
                settle.append((end - c) * dt)
                n_missed += 1
                continue
            lat.append(hit[0] * dt)
            ok = p[c:end] == y[c]
            run_start = None
            for i in range(end - c):
                if ok[i] and np.all(ok[i : min(i + hold, end - c)]):
                    run_start = i
                    break
            settle.append((run_start if run_start is not None else end - c) * dt)
            sw = np.nonzero(p[c:end][1:] != p[c:end][:-1])[0] + 1 + c
            sw_in = [j for j in sw if p[j] == y[c]]
            if p[c] == y[c] and p[c - 1] != y[c]:
                explained.add(int(c))
            elif sw_in:
                explained.add(int(sw_in[0]))
        all_sw = np.nonzero(p[1:] != p[:-1])[0] + 1
        spurious += sum(1 for j in all_sw if int(j) not in explained)
    minutes = total_frames * dt / 60.0
    return {
        "switch_latency_s": float(np.mean(lat)) if lat else 0.0,
        "settle_latency_s": float(np.mean(settle)) if settle else 0.0,
        "missed_changes": int(n_missed),
        "true_changes": int(len(lat)),
        "flicker_per_min": spurious / minutes if minutes > 0 else 0.0,
    }


def classification_report(pred: np.ndarray, label: np.ndarray, mask: np.ndarray, dt: float = 0.1) -> dict:
    """Table I columns, confusion matrix, precision/recall/F1, macro-F1, latency and flicker.

    Args: pred, label (E, T) int UserState values; mask (E, T) bool.  Accuracies and P/R/F1 in percent.
    """
    y, p = label[mask], pred[mask]
    conf = np.zeros((4, 4), int)
    np.add.at(conf, (y, p), 1)
    out: dict = {"accuracy": {}, "n_data": {}, "n_correct": {}, "precision": {}, "recall": {}, "f1": {}}
    f1s = []
    for s, nm in STATE_KEYS.items():
        n_s, c_s, col = int(conf[s].sum()), int(conf[s, s]), int(conf[:, s].sum())
        rec = c_s / n_s if n_s else 0.0
        prec = c_s / col if col else 0.0
        f1 = 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0
        f1s.append(f1)
        out["n_data"][nm], out["n_correct"][nm] = n_s, c_s
        out["accuracy"][nm] = 100.0 * rec
        out["precision"][nm], out["recall"][nm], out["f1"][nm] = 100.0 * prec, 100.0 * rec, 100.0 * f1
    out["n_data"]["total"], out["n_correct"]["total"] = int(conf.sum()), int(np.trace(conf))
    out["accuracy"]["total"] = 100.0 * np.trace(conf) / max(conf.sum(), 1)
    out["macro_f1"] = float(np.mean(f1s))
    out["confusion"] = conf.tolist()  # rows: true W, S, Sit, T; columns: predicted
    out.update(_switch_stats(pred, label, mask, dt))
    return out


# ---------------------------------------------------------------------------------------------------------
# the evaluation behind scripts/eval_classifier.py
# ---------------------------------------------------------------------------------------------------------


def _brief(rep: dict) -> dict:
    keys = ("accuracy", "n_data", "n_correct", "precision", "recall", "f1", "macro_f1", "confusion",
            "switch_latency_s", "settle_latency_s", "flicker_per_min", "missed_changes", "true_changes")
    return {k: rep[k] for k in keys}


def ethucy_check(tables, root=None, pos_std: float = 0.05, vel_alpha: float = 0.5, seed: int = 0) -> dict:
    """Walking fraction and walk<->stand switches per minute on the real ETH/UCY tracks.

    Speed per frame = exponentially smoothed (``vel_alpha``) finite differences of the positions at
    0.4 s/frame, optionally after adding the SPEC detector noise ``pos_std`` (m) to every position; the
    first frame of a run has no difference and is skipped.  Height and talk geometry are not in the data,
    so both classifiers can only answer walking or standing here.  ``root``: the data folder (one
    sub-folder per scene; FileNotFoundError when it holds none); None: the fallback
    ``../shared/data/eth_ucy``, and ``{"skipped": reason}`` when that is absent too.
    """
    from attend_jax.classify import hmm_np as temporal_np
    from attend_jax.data import ethucy

    r = ethucy.find_root(root)
    if r is None:
        return {"skipped": f"no --data DIR given and no ETH/UCY folder at {ethucy.FALLBACK_LABEL} "
                           "(attend-data ethucy --dest DIR fetches it)"}
    tracks = [t for sc in ethucy.SCENES if (r / sc / "obsmat.txt").exists() for t in ethucy.load_tracks(r / sc)]
    rng = np.random.default_rng(seed)
    out: dict = {"frames": 0, "tracks": len(tracks)}
    for noise_name, std in (("no_noise", 0.0), ("spec_noise", pos_std)):
        walk = {"cascade": 0, "temporal": 0}
        flick = {"cascade": 0, "temporal": 0}
        n_frames = 0
        for tr in tracks:
            p = tr + std * rng.standard_normal(tr.shape)
            d = np.diff(p, axis=0) / ethucy.FRAME_DT
            v = np.zeros_like(d)
            v[0] = d[0]
            for i in range(1, len(d)):
                v[i] = vel_alpha * d[i] + (1.0 - vel_alpha) * v[i - 1]
            ev = np.zeros((len(v), 3), bool)
            ev[:, 0] = np.sqrt(np.sum(v.astype(np.float32) ** 2, axis=1)) > np.float32(classify_np.WALK_SPEED)
            preds = {
                "cascade": classify_np.state_from_evidence(ev),
                "temporal": temporal_np.filter_sequence(ev, tables, dt=ethucy.FRAME_DT),
            }
            n_frames += len(v)
            for nm, pr in preds.items():
                walk[nm] += int(np.sum(pr == W))
                flick[nm] += int(np.sum(pr[1:] != pr[:-1]))
        minutes = n_frames * ethucy.FRAME_DT / 60.0
        out["frames"] = n_frames
        out[noise_name] = {
            nm: {"walking_fraction": walk[nm] / n_frames, "walk_stand_switches_per_min": flick[nm] / minutes}
            for nm in walk
        }
    return out


def evaluate(seed: int = 0, heldout_seed: int = 1, fit: bool = False, eth_root=None) -> dict:
    """Cascade vs HMM filter on the calibrated set and on a held-out set (other seed, worse detector).

    ``fit=True`` refits the emission table on the calibrated set (otherwise the stored default, which
    was fitted the same way, is used).  ``eth_root``: the ETH/UCY folder of :func:`ethucy_check` (None: its
    fallback).  Returns the JSON-able report of ``scripts/eval_classifier.py``.
    """
    from attend_jax.classify import hmm_np as temporal_np

    ds = make_dataset(seed, DatasetKnobs())
    tables = temporal_np.HmmTables()
    if fit:
        tables = temporal_np.HmmTables(temporal_np.fit_emissions(ds.evidence[ds.mask], ds.label[ds.mask]))
    ho = make_dataset(heldout_seed, HELDOUT_KNOBS)

    def both(d: Dataset) -> dict:
        pc = classify_np.state_from_evidence(d.evidence)
        pt = temporal_np.filter_sequence(d.evidence, tables)
        return {"cascade": _brief(classification_report(pc, d.label, d.mask)),
                "temporal": _brief(classification_report(pt, d.label, d.mask))}

    main = both(ds)
    return {
        "paper": {"accuracy": PAPER_ACCURACY, "n_data": {STATE_KEYS[s]: c for s, c in PAPER_COUNTS.items()}},
        "cascade": main["cascade"],
        "temporal": main["temporal"],
        "heldout": both(ho),
        "settings": {
            "seed": seed, "heldout_seed": heldout_seed,
            "knobs": dataclasses.asdict(DatasetKnobs()), "heldout_knobs": dataclasses.asdict(HELDOUT_KNOBS),
            "hmm_p_bits": np.asarray(tables.p_bits).tolist(), "hmm_switch_prob": tables.switch_prob,
        },
        "ethucy": ethucy_check(tables, eth_root),
    }
