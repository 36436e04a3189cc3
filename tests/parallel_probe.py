"""Run a tiny DDPG training and a tiny protocol, write what they produced and how the arrays were laid out.

    python tests/parallel_probe.py OUT_DIR [sweep]

Run by ``tests/test_parallel.py`` in subprocesses, once on one CPU device and once with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` (or as two processes of one device each, joined by
``ATTEND_JAX_COORDINATOR`` etc.), which it compares.  Process 0 writes ``OUT_DIR/probe.json`` (device
count, the layouts seen, the training log, the protocol report) and ``OUT_DIR/arrays.npz`` (the exported
actor, the protocol's per-case arrays).  ``sweep``: instead, sweeps of 2 and of 3 seeds, and ``probe.json``
holds their rows and the layouts of their training states.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax
import numpy as np
from stub_env import make_stub_factory

from attend_jax import parallel
from attend_jax.agents.ddpg import train as tr
from attend_jax.config import load_config
from attend_jax.eval.protocol import get_protocol, protocol_config
from attend_jax.policy_io.format import load_policy

TRAIN = [
    "train.n_envs=4",
    "train.batch_size=16",
    "train.buffer_bytes=400000",
    "train.learning_starts=16",
    "train.steps_per_chunk=4",
    "train.updates_per_step=1.0",
    "train.network=mlp",
    "train.log_every_chunks=1",
    "train.checkpoint_every_chunks=100",
    "train.total_env_steps=48",
    "eval.train_trials=0",
]
CASES, STEPS = 3, 12  # an odd case count: two devices pad it to 4


def _layout(x: jax.Array) -> list:
    """(devices holding it, shape of the first addressable shard)."""
    return [len(x.sharding.device_set), list(x.addressable_shards[0].data.shape)]


def main(out: Path) -> None:
    parallel.initialize_distributed()  # from the environment; a no-op in the single-process runs
    out.mkdir(parents=True, exist_ok=True)
    seen: list[dict] = []
    make_runner = tr.make_chunk_runner

    def recording_runner(learner, vmapped=False):  # records the TrainState's layout before and after chunks
        run = make_runner(learner, vmapped)

        def wrapped(ts, do_update):
            before = {"obs": _layout(ts.obs), "buffer.obs": _layout(ts.buffer.obs), "actor": _layout(
                jax.tree.leaves(ts.nets.actor)[0])}
            ts, m = run(ts, do_update)
            seen.append({"before": before, "after_obs": _layout(ts.obs), "after_buffer": _layout(ts.buffer.obs)})
            return ts, m

        return wrapped

    tr.make_chunk_runner = recording_runner
    errors = {}
    try:  # refused before anything compiles (one device: nothing to divide, so not run)
        if jax.device_count() == 1:
            raise tr.TrainError("one device")
        tr.train(load_config(None, [*TRAIN, "train.n_envs=3"]), out / "odd", env_factory=make_stub_factory((6,)),
                 progress=False)
    except tr.TrainError as e:
        errors["n_envs=3"] = str(e)
    summary = tr.train(load_config(None, TRAIN), out / "run", env_factory=make_stub_factory((6,)), progress=False)

    proto = get_protocol("geometric", protocol_config("geometric"), world="configs/worlds/env2.yaml",
                         max_steps=STEPS, chunk=6)
    per_case = jax.device_get(proto.run(*proto.reset(np.arange(CASES, dtype=np.int32))))
    run_inputs = [[len(s.device_set) for s in jax.tree.leaves(c.input_shardings)]
                  for sig, c in proto._compiled.items() if sig[0] == "run"]
    flat = {f"case/{k}": np.asarray(v) for k, v in per_case.items() if k != "reward_terms"}
    flat.update({f"case/reward_terms/{k}": np.asarray(v) for k, v in per_case["reward_terms"].items()})
    if not parallel.is_primary():  # process 0 wrote the run's files (the others may not see them yet)
        return
    _, actor = load_policy(out / "run")
    log = [json.loads(x) for x in (out / "run" / "log.jsonl").read_text().splitlines()]
    np.savez(out / "arrays.npz", **{f"actor/{k}": v for k, v in actor.items()}, **flat)
    (out / "probe.json").write_text(json.dumps({
        "devices": jax.device_count(), "processes": jax.process_count(), "chunks": seen, "errors": errors, "updates": summary["updates"],
        "log": log, "protocol_run_input_devices": run_inputs, "report": proto.report(per_case),
    }, default=float))


def sweeps(out: Path) -> None:
    """Sweeps of 2 seeds (the run axis divides over 2 devices) and 3 seeds (each run's 4 envs do)."""
    from attend_jax.agents.ddpg import sweep as sw

    seen: list[dict] = []
    make_runner = sw.make_chunk_runner

    def recording_runner(learner, vmapped=False):
        run = make_runner(learner, vmapped)

        def wrapped(ts, do_update):
            ts, m = run(ts, do_update)
            seen.append({"obs": _layout(ts.obs), "buffer.obs": _layout(ts.buffer.obs)})
            return ts, m

        return wrapped

    sw.make_chunk_runner = recording_runner
    res = {}
    for seeds in (2, 3):
        rows = sw.sweep(load_config(None, [*TRAIN, "eval.train_trials=4"]), seeds, {}, out / f"sweep{seeds}",
                        env_factory=make_stub_factory((6,)), progress=False)
        res[seeds] = {"rows": rows, "layout": seen[-1]}
    out.mkdir(parents=True, exist_ok=True)
    (out / "probe.json").write_text(json.dumps({"devices": jax.device_count(), "sweeps": res}, default=float))


if __name__ == "__main__":
    (sweeps if sys.argv[2:] == ["sweep"] else main)(Path(sys.argv[1]))
