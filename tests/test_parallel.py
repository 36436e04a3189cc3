"""Data parallelism (attend_jax.parallel): a 2-device CPU run of a tiny training and a tiny protocol gives the
1-device numbers with the batch really split; the single-device no-ops; the multi-host flag checks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from attend_jax import parallel
from attend_jax.agents.ddpg.sharding import check_envs, shard_sweep_state, shard_train_state

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT / "tests" / "parallel_probe.py"
N_ENVS, ROWS, OBS = 4, 2173, 6  # tests/parallel_probe.py: train.n_envs, the replay rows that 400 kB gives, (6,)
EXACT = ("success", "collision", "lost", "time_limit", "ended", "length", "intrusions", "intrusion_steps",
         "zone_steps", "collision_with", "lost_outrun", "lost_in_window", "end_phase")


def _probes(tmp_path: Path) -> tuple[dict, dict, dict, dict]:
    """Run the probe on one and on two CPU devices at once; (json, arrays) of each."""
    procs = {}
    for n in (1, 2):
        env = dict(os.environ)
        flags = env.get("XLA_FLAGS", "")
        env["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={n}".strip()
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "tests"), env.get("PYTHONPATH", "")])
        env.pop(parallel.SWITCH, None)
        procs[n] = subprocess.Popen([sys.executable, str(PROBE), str(tmp_path / f"d{n}")], cwd=ROOT, env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for n, p in procs.items():
        log, _ = p.communicate(timeout=900)
        assert p.returncode == 0, f"{n} device(s):\n{log[-3000:]}"
    load = lambda n: (json.loads((tmp_path / f"d{n}" / "probe.json").read_text()),  # noqa: E731
                      dict(np.load(tmp_path / f"d{n}" / "arrays.npz")))
    (j1, a1), (j2, a2) = load(1), load(2)
    return j1, a1, j2, a2


def test_two_devices_split_the_batch_and_match_one_device(tmp_path):
    j1, a1, j2, a2 = _probes(tmp_path)
    assert (j1["devices"], j2["devices"]) == (1, 2)
    # the env batch and the replay ring are split (half the envs per device), the networks replicated,
    # before and after every chunk
    assert len(j2["chunks"]) == 3
    for c in j2["chunks"]:
        assert c["before"]["obs"] == c["after_obs"] == [2, [N_ENVS // 2, OBS]]
        assert c["before"]["buffer.obs"] == c["after_buffer"] == [2, [ROWS, N_ENVS // 2, OBS]]
        assert c["before"]["actor"][0] == 2
    assert all(c["before"]["obs"] == [1, [N_ENVS, OBS]] for c in j1["chunks"])
    # every input of the compiled protocol rollout is laid out over both devices (3 cases padded to 4)
    assert j2["protocol_run_input_devices"] and all(d == 2 for d in j2["protocol_run_input_devices"][0])
    assert j2["errors"]["n_envs=3"] == ("train.n_envs=3 does not divide over 2 devices: use a multiple of 2 "
                                        "(or ATTEND_JAX_SHARD=0 for one device)")
    # the same numbers: training log (minus the throughput), exported actor, protocol per case and report
    assert j1["updates"] == j2["updates"] == 8
    assert len(j1["log"]) == len(j2["log"]) == 3
    for r1, r2 in zip(j1["log"], j2["log"], strict=True):
        assert r1.keys() == r2.keys()
        for k in r1:
            if k != "env_steps_per_s":
                assert r2[k] == pytest.approx(r1[k], rel=1e-5, abs=1e-6), k
    assert a1.keys() == a2.keys()
    for k in a1:
        name = k.rsplit("/", 1)[-1]
        if k.startswith("case/") and name in EXACT:
            np.testing.assert_array_equal(a2[k], a1[k], err_msg=k)
        else:
            np.testing.assert_allclose(a2[k], a1[k], rtol=1e-5, atol=1e-6, err_msg=k)
    assert a1["case/length"].shape == (3,)
    r1, r2 = j1["report"], j2["report"]
    for k in ("trials", "goal", "collision", "lost", "time_limit", "unfinished", "case_list_version"):
        assert r1[k] == r2[k], k


def test_one_device_is_a_no_op():
    assert parallel.device_count() == 1 and not parallel.enabled()
    tree = {"a": jnp.arange(3.0), "b": (jnp.zeros((3, 2)),)}
    for out in (parallel.shard_batch(tree), parallel.replicate(tree), parallel.shard_cases(tree),
                parallel.take_cases(tree, 2), shard_train_state(tree, 3), shard_sweep_state(tree, 3, 3)):
        assert out is tree
    check_envs(7)  # anything divides over one device
    assert [parallel.padded_size(n) for n in (1, 3, 4)] == [1, 3, 4]


def test_single_process_without_a_coordinator(monkeypatch):
    for name in (parallel.ENV_COORDINATOR, parallel.ENV_NUM_PROCESSES, parallel.ENV_PROCESS_ID):
        monkeypatch.delenv(name, raising=False)
    assert parallel.initialize_distributed() is False


@pytest.mark.parametrize(("args", "env", "msg"), [
    (("h:1", None, None), {}, "--coordinator h:1: also give --num-processes and --process-id "
                              "(or ATTEND_JAX_NUM_PROCESSES / ATTEND_JAX_PROCESS_ID)"),
    (("h:1", 2, 2), {}, "--process-id 2: must lie in 0..1 (--num-processes)"),
    ((None, None, None), {"ATTEND_JAX_COORDINATOR": "h:1", "ATTEND_JAX_NUM_PROCESSES": "two"},
     "ATTEND_JAX_NUM_PROCESSES='two': not an integer"),
])
def test_distributed_setup_errors_name_the_flag(monkeypatch, args, env, msg):
    for name in (parallel.ENV_COORDINATOR, parallel.ENV_NUM_PROCESSES, parallel.ENV_PROCESS_ID):
        monkeypatch.delenv(name, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(parallel.ParallelError) as e:
        parallel.initialize_distributed(*args)
    assert str(e.value) == msg
