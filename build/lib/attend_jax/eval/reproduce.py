"""Regenerate the paper's Tables I, III and IV (Sec. III-C and V) next to the paper's own numbers.

- **Table I** (user-state classifier): :func:`reproduce_table1` runs :func:`attend_jax.classify.dataset.evaluate`
  (the paper's cascade and the HMM filter on the synthetic stand-in for the paper's lab dataset, which is
  not public) and writes ``table1.json`` + ``table1.md``.
- **Table III** (representations LID / LM / LDM / OI at 50 x 50) and **Table IV** (LDM at N = 25, 38, 50,
  75, 100): :func:`reproduce_table` trains one policy per row (the config's ``train`` section: plain DDPG
  by default, or TD3+BC on expert demonstrations with the --set overrides of docs/RESULTS.md) on
  ``env.world`` (env1) with the walk
  scenario of ``configs/walk.yaml`` and a stated env-step budget per row, evaluates each with the protocol
  (:mod:`attend_jax.eval.protocol`, ``trials`` seeded cases on ``env.test_world`` = env2, target on the
  designated route) and writes ``<table>.json`` (every row: our report and the paper's row),
  ``<table>.md`` (our row beside the paper's) and ``<table>_curves.png`` (in-training evaluation success
  rate and return against env steps and wall time, from each run's ``log.jsonl``).

**Row configs.**  ``configs/walk.yaml`` (or ``config``), then the row's defaults, then the caller's
``section.key=value`` overrides, then the row's fixed values and ``train.total_env_steps = budget``.  Table III
rows fix ``obs.kind`` (default ``obs.resolution`` 50, the caption's, which an override may change); Table
IV rows fix ``obs.kind = ldm`` and ``obs.resolution``.  Overriding a fixed key or
``train.total_env_steps`` is an error.  The LID row always uses ``train.network = mlp``, the only network
for a flat observation (the paper: "we modify the feature extraction part of the network"); the map rows
(LM, LDM, OI) use the config's ``train.network``.  The protocol evaluates each run with the same
overrides plus ``env.designated_route = true`` (:func:`attend_jax.eval.protocol.protocol_config`).

**Runs and reuse.**  Row runs live in ``<out>/runs/<kind>-n<resolution>`` (Table III's LDM row and Table
IV's 50 row are the same run and share it, as the paper's identical rows suggest).  A run directory with
``policy.json`` is finished and is reused without retraining, after checking that its saved
``config.yaml`` equals the row's config (otherwise :class:`~attend_jax.config.ConfigError` names the
differing keys); one with checkpoints but no ``policy.json`` was interrupted and is resumed from its newest
checkpoint; one with neither starts afresh (a stale ``log.jsonl`` / ``tb/`` is removed first).  The
protocol report is cached in the run's ``eval.json`` and reused while the policy file, the number of
trials, the episode cut and the case-list version are unchanged.  So an interrupted reproduce, rerun with
the same arguments, continues where it stopped.

Training curves (``<table>_curves.png``) come from :mod:`attend_jax.eval.curves`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from attend_jax.config import Config, ConfigError, config_to_dict, load_config, parse_override
from attend_jax.eval.curves import plot_curves, read_curves

#: where the typed-in paper numbers come from
PAPER_REF = ("the paper (Kohari, Miura & Oishi), Sec. V, Tables III and IV: 500 trials on "
             "environment 2 after training on environment 1 for \"10,000 epochs\" (no env-step count is given)")
PAPER_REF_T1 = ("the paper (Kohari, Miura & Oishi), Sec. III-C, Table I: 48,087 detections of "
                "eight lab members (a dataset that is not public)")

#: the report columns of Tables III / IV, in the paper's order (names as in attend_jax.eval.protocol)
REWARD_COLUMNS = ("total", "relative_position", "trans_acc", "rot_acc", "heading", "episode_end")
REWARD_HEADERS = ("Total", "Relative pos.", "Trans. acc.", "Rot. acc.", "Heading", "Episode end")


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table III / IV: averaged duration [s], counts, averaged reward per term."""

    duration_s: float  # s, "averaged duration" (over all trials: rows with 0 goals have durations > 0)
    trials: int
    goal: int
    collision: int  # collision and lost may both happen in one trial (the paper's note)
    lost: int
    total: float
    relative_position: float
    trans_acc: float
    rot_acc: float
    heading: float
    episode_end: float


#: paper Table III (state space representations, local maps 50 x 50), typed from the paper
PAPER_TABLE3: dict[str, PaperRow] = {
    "lid": PaperRow(3.7, 500, 0, 497, 20, -21.5, -2.3, -3.1, -0.3, -5.5, -10.3),
    "lm": PaperRow(2.7, 500, 0, 500, 14, -21.0, -2.3, -2.6, -0.5, -5.3, -10.3),
    "ldm": PaperRow(49.4, 500, 104, 408, 4, 44.3, 67.6, -4.6, -1.3, -9.2, -8.2),
    "oi": PaperRow(3.5, 500, 0, 477, 274, -21.7, -2.5, -0.6, -2.2, -1.4, -15.0),
}
#: paper Table IV (LDM at each local-map resolution N x N), typed from the paper
PAPER_TABLE4: dict[int, PaperRow] = {
    25: PaperRow(2.7, 500, 0, 495, 14, -17.8, -1.7, -0.9, -0.2, -4.8, -10.2),
    38: PaperRow(47.7, 500, 97, 393, 19, 23.6, 47.4, -5.1, -2.9, -7.5, -8.2),
    50: PaperRow(49.4, 500, 104, 408, 4, 44.3, 67.6, -4.6, -1.3, -9.2, -8.2),
    75: PaperRow(2.8, 500, 1, 486, 33, -25.1, -6.6, -1.0, -0.8, -6.4, -10.4),
    100: PaperRow(2.2, 500, 1, 490, 65, -24.6, -6.1, -0.6, -2.6, -4.2, -11.1),
}
#: paper Table I: state -> (# of data, # of correct classifications, accuracy [%]), typed from the paper
PAPER_TABLE1: dict[str, tuple[int, int, float]] = {
    "standing": (9618, 8317, 86.5),
    "sitting": (7409, 7165, 96.7),
    "walking": (12198, 11553, 94.7),
    "talking": (18862, 14364, 76.2),
    "total": (48087, 41399, 86.1),
}
T1_LABELS = {"standing": "Stand", "sitting": "Sit", "walking": "Walk", "talking": "Talk", "total": "Total"}


@dataclass(frozen=True)
class Row:
    """One table row: its label, the run it needs (``kind``, ``resolution``) and the paper's numbers."""

    key: str  # name in --only ("ldm", "50")
    label: str  # first column of the markdown ("LDM", "50")
    kind: str  # obs.kind
    resolution: int | None  # obs.resolution fixed by the row; None = config default (Table III: 50)
    paper: PaperRow


@dataclass(frozen=True)
class TableSpec:
    name: str  # "table3"
    title: str
    first_column: str
    fixed_keys: tuple[str, ...]  # overrides that would change the row's identity (rejected)
    rows: tuple[Row, ...]


TABLES: dict[str, TableSpec] = {
    "table3": TableSpec(
        "table3", "Table III: state-space representations (local maps N x N)", "State space",
        ("obs.kind",),
        tuple(Row(k, k.upper(), k, None, PAPER_TABLE3[k]) for k in ("lid", "lm", "ldm", "oi"))),
    "table4": TableSpec(
        "table4", "Table IV: local-map resolution, LDM", "Resolution",
        ("obs.kind", "obs.resolution"),
        tuple(Row(str(n), str(n), "ldm", n, PAPER_TABLE4[n]) for n in (25, 38, 50, 75, 100))),
}
TABLE3_RESOLUTION = 50  # cells, Table III's caption: "The resolution of the local maps is 50x50"
FLAT_NETWORK = "mlp"  # the only train.network for a flat (LID) observation


# --------------------------------------------------------------------------------------------------------
# rows and their configs
# --------------------------------------------------------------------------------------------------------


def select_rows(table: str, only: Sequence[str] | None = None) -> tuple[Row, ...]:
    """The rows of ``table`` (``table3`` / ``table4``), restricted to the keys in ``only`` (table order)."""
    if table not in TABLES:
        raise ConfigError(f"table: {table!r} is not one of {', '.join(TABLES)}")
    rows = TABLES[table].rows
    if not only:
        return rows
    keys = [k.strip().lower() for k in only if k.strip()]
    known = [r.key for r in rows]
    bad = [k for k in keys if k not in known]
    if bad:
        raise ConfigError(f"--only: {', '.join(bad)} not a row of {table} (rows: {', '.join(known)})")
    return tuple(r for r in rows if r.key in keys)


def row_overrides(table: str, row: Row, budget_env_steps: int, overrides: Sequence[str] = ()) -> list[str]:
    """The ``section.key=value`` list that turns the base config into ``row``'s training config."""
    if budget_env_steps < 1:
        raise ConfigError(f"--budget-env-steps: must be >= 1, got {budget_env_steps}")
    spec = TABLES[table]
    for text in overrides:
        key = ".".join(parse_override(text)[0])
        if key in (*spec.fixed_keys, "train.total_env_steps"):
            what = "--budget-env-steps" if key == "train.total_env_steps" else f"the {table} rows"
            raise ConfigError(f"--set {text}: {key} is set by {what}; it cannot be overridden")
    defaults = [] if row.resolution is not None else [f"obs.resolution={TABLE3_RESOLUTION}"]
    fixed = [f"obs.kind={row.kind}", f"train.total_env_steps={int(budget_env_steps)}"]
    if row.resolution is not None:
        fixed.append(f"obs.resolution={row.resolution}")
    if row.kind == "lid":
        fixed.append(f"train.network={FLAT_NETWORK}")
    return [*defaults, *overrides, *fixed]


def run_dir_name(cfg: Config) -> str:
    """``<kind>-n<resolution>``: the run directory of a row (rows with equal configs share it)."""
    return f"{cfg.obs.kind}-n{cfg.obs.resolution}"


def _dict_diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b), key=str):
            out += _dict_diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def _yaml_roundtrip(cfg: Config) -> dict:
    return yaml.safe_load(yaml.safe_dump(config_to_dict(cfg), sort_keys=False))


# --------------------------------------------------------------------------------------------------------
# training and evaluation of one row
# --------------------------------------------------------------------------------------------------------


def train_row(cfg: Config, run_dir: str | Path, progress: bool = True) -> dict[str, Any]:
    """Train (or resume, or reuse) the run in ``run_dir``; returns ``{"status": trained|resumed|reused,
    "summary": the train summary or None}``.  The summary is kept in ``run_dir/train_summary.json``."""
    from attend_jax.agents.ddpg.train import train

    run = Path(run_dir)
    summary_path = run / "train_summary.json"
    if (run / "policy.json").is_file():
        saved_path = run / "config.yaml"
        if saved_path.is_file():
            # loaded as a config, so that sections and fields added since the run (at their defaults) match
            diff = _dict_diff(_yaml_roundtrip(load_config(saved_path)), _yaml_roundtrip(cfg))
            if diff:
                raise ConfigError(f"{run}: holds a finished run whose config differs in {', '.join(diff)} "
                                  f"(choose another --out or remove that directory)")
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None
        return {"status": "reused", "summary": summary}
    ckpt = run / "checkpoints"
    resume = ckpt.is_dir() and any(p.name.isdigit() for p in ckpt.iterdir())
    if not resume:  # a run stopped before its first checkpoint: its log would mix two runs
        for stale in ("log.jsonl", "tb"):
            p = run / stale
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    summary = train(cfg, run, resume=resume, progress=progress)
    summary_path.write_text(json.dumps(summary, indent=1, default=str))
    return {"status": "resumed" if resume else "trained", "summary": summary}


def evaluate_row(run_dir: str | Path, config: str | Path, overrides: Sequence[str], trials: int,
                 max_steps: int | None = None) -> dict[str, Any]:
    """The protocol report of the policy in ``run_dir`` (cached in ``run_dir/eval.json``); returns
    ``{"report": ..., "timing": {compile_s, run_s}, "cached": bool}``."""
    from attend_jax.eval.cases import case_list_version
    from attend_jax.eval.protocol import evaluate, protocol_config

    run = Path(run_dir)
    cfg = protocol_config(str(run), str(config), None, tuple(overrides))
    version = case_list_version(cfg, cfg.env.test_world, trials)
    mtime = (run / "policy.npz").stat().st_mtime_ns
    cache = run / "eval.json"
    if cache.is_file():
        old = json.loads(cache.read_text())
        if (old.get("policy_mtime_ns") == mtime and old.get("max_steps_arg") == max_steps
                and old["report"].get("trials") == trials and old["report"].get("case_list_version") == version):
            return {"report": old["report"], "timing": old["timing"], "cached": True}
    report, timing = evaluate(str(run), cfg, trials=trials, max_steps=max_steps)
    cache.write_text(json.dumps({"report": report, "timing": timing, "policy_mtime_ns": mtime,
                                 "max_steps_arg": max_steps}, indent=1))
    return {"report": report, "timing": timing, "cached": False}


# --------------------------------------------------------------------------------------------------------
# markdown
# --------------------------------------------------------------------------------------------------------


def _f(x: float | None, nd: int = 1) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def ours_cells(report: dict[str, Any]) -> list[str]:
    """Our row's cells in the paper's column order: duration (all trials), trial, goal, collision, lost,
    then the averaged reward total and per term (one decimal, like the paper)."""
    r = report["avg_reward"]
    return [_f(report["avg_duration_all_s"]), str(report["trials"]), str(report["goal"]),
            str(report["collision"]), str(report["lost"]), *(_f(r[c]) for c in REWARD_COLUMNS)]


def paper_cells(p: PaperRow) -> list[str]:
    return [_f(p.duration_s), str(p.trials), str(p.goal), str(p.collision), str(p.lost),
            *(_f(getattr(p, c)) for c in REWARD_COLUMNS)]


def _md_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def trainer_label(t: Any) -> str:
    """What a ``train`` config section trains, in words: DDPG, or TD3 when all three TD3 switches are on (the
    switches named otherwise), + BC with its weight, the expert driving the env steps or labelling them, and
    an initial actor."""
    td3 = [n for n, on in (("twin critics", t.twin_critics), ("target smoothing", t.target_noise > 0.0),
                           ("policy delay", t.policy_delay > 1)) if on]
    algo = "TD3" if len(td3) == 3 else "DDPG" + (f" with {', '.join(td3)}" if td3 else "")
    parts = [f"{algo}+BC (bc_alpha {t.bc_alpha:g})" if t.bc_alpha > 0.0 else algo]
    if t.expert_steps > 0:
        span = "all" if t.expert_steps >= t.total_env_steps else f"the first {t.expert_steps:,}"
        parts.append(f"the `{t.expert}` expert drives {span} env steps (OU noise sigma {t.ou_sigma:g})")
    if t.expert_labels:
        parts.append(f"BC toward the `{t.expert}` expert's action at every visited state")
    if t.init_actor:
        parts.append(f"actor initialised from `{t.init_actor}`")
    return ", ".join(parts)


def table_markdown(result: dict[str, Any]) -> str:
    """The markdown of a Table III / IV result (see :func:`reproduce_table`)."""
    spec = TABLES[result["table"]]
    trainer = result.get("trainer") or trainer_label(load_config(
        result["config"], [*result["overrides"], f"train.total_env_steps={result['budget_env_steps']}"]).train)
    versions = sorted({r["report"]["case_list_version"] for r in result["rows"]})
    res = sorted({r["resolution"] for r in result["rows"]})
    title = spec.title.replace("N x N", " / ".join(f"{n}x{n}" for n in res))
    head = [spec.first_column, "source", "Averaged duration [s]", "Trial", "Goal", "Collision", "Lost",
            *REWARD_HEADERS, "Goal-episode duration [s]", "Time limit"]
    lines = [
        f"### {title}",
        "",
        f"- Ours: {trainer}; trained on `{result['train_world']}` (scenario `walk`) for "
        f"**{result['budget_env_steps']:,} "
        f"env steps per row**, evaluated with the protocol on `{result['test_world']}`, {result['trials']} trials, "
        f"case list `{', '.join(versions)}`" + (f", episodes cut at {result['max_steps']} steps"
                                                 if result["max_steps"] else "") + ".",
        f"- Paper: {PAPER_REF}.",
        f"- Command: `{result['command']}`",
        "",
        _md_row(head),
        _md_row(["---"] * len(head)),
    ]
    for r in result["rows"]:
        rep = r["report"]
        lines.append(_md_row([r["label"], "ours", *ours_cells(rep), _f(rep["avg_duration_s"]),
                              str(rep["time_limit"])]))
        lines.append(_md_row([r["label"], "paper", *paper_cells(PaperRow(**r["paper"])), "–", "–"]))
    lines += [
        "",
        "Averaged duration: mean episode duration over all trials (the paper's rows with 0 goals have "
        "durations > 0, so its column averages every trial); goal-episode duration: over goal trials only. "
        "Collision and lost may both be counted in one trial, as in the paper. Rewards: mean over trials of "
        "each episode's summed reward.",
        "",
        _md_row(["run", "network", "env steps", "updates", "train wall [s]", "env steps/s", "status", "dir"]),
        _md_row(["---"] * 8),
    ]
    for r in result["rows"]:
        s = r["train"] or {}
        lines.append(_md_row([r["label"], r["network"], f"{s.get('env_steps', '–')}", f"{s.get('updates', '–')}",
                              _f(s.get("wall_s")), _f(s.get("env_steps_per_s"), 0), r["status"], f"`{r['run_dir']}`"]))
    return "\n".join(lines) + "\n"


def table1_markdown(rep: dict[str, Any], command: str) -> str:
    """The markdown of the Table I result (``rep`` = :func:`attend_jax.classify.dataset.evaluate`)."""
    cas, tmp = rep["cascade"], rep["temporal"]
    head = ["State", "# of data (paper)", "# correct (paper)", "Accuracy [%] (paper)", "# of data (ours)",
            "# correct (ours, cascade)", "Accuracy [%] (ours, cascade)", "Δ [pp]", "Accuracy [%] (ours, HMM filter)"]
    lines = [
        "### Table I: user-state classification accuracy",
        "",
        "- Ours: the paper's rule cascade (Sec. III-B) on the synthetic stand-in dataset of "
        "`attend_jax/classify/dataset.py` (seed 0, the paper's class counts; detector knobs calibrated against "
        "Table I, see docs/CLASSIFIER.md), and the HMM filter beyond the paper on the same frames.",
        f"- Paper: {PAPER_REF_T1}.",
        f"- Command: `{command}`",
        "",
        _md_row(head),
        _md_row(["---"] * len(head)),
    ]
    for s, lab in T1_LABELS.items():
        n, c, a = PAPER_TABLE1[s]
        lines.append(_md_row([lab, str(n), str(c), _f(a), str(cas["n_data"][s]), str(cas["n_correct"][s]),
                              _f(cas["accuracy"][s]), f"{cas['accuracy'][s] - a:+.1f}", _f(tmp["accuracy"][s])]))
    ho = rep["heldout"]
    lines += [
        "",
        f"Macro-F1: cascade {cas['macro_f1']:.3f}, HMM filter {tmp['macro_f1']:.3f}. Held-out set (seed "
        f"{rep['settings']['heldout_seed']}, a worse detector): total accuracy cascade "
        f"{ho['cascade']['accuracy']['total']:.1f} %, HMM filter {ho['temporal']['accuracy']['total']:.1f} %. "
        f"Switch latency cascade {cas['switch_latency_s']:.2f} s / filter {tmp['switch_latency_s']:.2f} s; "
        f"flicker {cas['flicker_per_min']:.0f} / {tmp['flicker_per_min']:.0f} per min.",
    ]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------------------
# the tables
# --------------------------------------------------------------------------------------------------------


def reproduce_table(table: str, budget_env_steps: int, trials: int = 500, out: str | Path = "runs/reproduce",
                    overrides: Sequence[str] = (), only: Sequence[str] | None = None,
                    config: str | Path = "configs/walk.yaml", max_steps: int | None = None,
                    progress: bool = True, command: str = "") -> dict[str, Any]:
    """Train + evaluate every selected row of ``table`` (``table3`` / ``table4``) and write
    ``<out>/<table>.json``, ``<out>/<table>.md`` and ``<out>/<table>_curves.png``; returns the JSON dict.

    budget_env_steps: env steps (summed over envs) per row; trials: protocol cases per row; overrides:
    ``section.key=value`` for every row; only: row keys (``lid``, ``50`` ...); max_steps: cut evaluation
    episodes (tests).  See the module docstring for configs, reuse and resume."""
    from attend_jax.paths import resolve_path

    if trials < 1:
        raise ConfigError(f"--trials: must be >= 1, got {trials}")
    rows = select_rows(table, only)
    cfg_path = resolve_path(str(config))
    out_dir = Path(out)
    t0 = time.perf_counter()
    results = []
    curves: dict[str, dict[str, list[float]]] = {}
    for row in rows:
        sets = row_overrides(table, row, budget_env_steps, overrides)
        cfg = load_config(cfg_path, sets)
        run = out_dir / "runs" / run_dir_name(cfg)
        tr = train_row(cfg, run, progress=progress)
        ev = evaluate_row(run, cfg_path, sets, trials, max_steps)
        curves[row.label] = read_curves(run)
        results.append({
            "key": row.key, "label": row.label, "kind": cfg.obs.kind, "resolution": cfg.obs.resolution,
            "network": cfg.train.network, "run_dir": str(run), "status": tr["status"],
            "train": tr["summary"], "report": ev["report"], "eval_timing": ev["timing"],
            "eval_cached": ev["cached"], "paper": dataclasses.asdict(row.paper), "overrides": sets,
        })
    base = load_config(cfg_path, list(overrides))
    result = {
        "table": table, "budget_env_steps": int(budget_env_steps), "trials": int(trials),
        "max_steps": max_steps, "config": str(config), "overrides": list(overrides), "command": command,
        "train_world": base.env.world, "test_world": base.env.test_world, "trainer": trainer_label(cfg.train),
        "case_list_versions": sorted({r["report"]["case_list_version"] for r in results}),
        "paper_source": PAPER_REF, "wall_s": time.perf_counter() - t0, "rows": results,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / f"{table}.json").write_text(json.dumps(result, indent=1, default=str))
    (out_dir / f"{table}.md").write_text(table_markdown(result))
    plot_curves(curves, out_dir / f"{table}_curves.png",
                f"{TABLES[table].title.split(':')[0]}: {budget_env_steps:,} env steps per row")
    return result


def reproduce_table1(out: str | Path = "runs/reproduce", command: str = "", seed: int = 0) -> dict[str, Any]:
    """Evaluate the classifier (:func:`attend_jax.classify.dataset.evaluate`, dataset seed ``seed``) and
    write ``<out>/table1.json`` (its report plus the paper's table) and ``<out>/table1.md``."""
    from attend_jax.classify import report as classify_report

    rep = classify_report.evaluate(seed=seed)
    result = {"table": "table1", "command": command, "paper_source": PAPER_REF_T1,
              "paper_table1": {s: {"n_data": n, "n_correct": c, "accuracy": a} for s, (n, c, a) in PAPER_TABLE1.items()},
              "report": rep}
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "table1.json").write_text(json.dumps(result, indent=1, default=float))
    (out_dir / "table1.md").write_text(table1_markdown(rep, command))
    return result
