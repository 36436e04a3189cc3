"""Data parallelism over local devices and hosts: one 1-D device mesh, the batch axis split over it.

The training loop's env batch (``train.n_envs``), the protocol's cases and a sweep's runs are independent
rows, so they are split evenly over every device (``jax.devices()``: all local GPUs, or every host's after
:func:`initialize_distributed`) with a :class:`jax.sharding.NamedSharding` of the mesh axis :data:`AXIS`;
everything else (networks, optimiser states, hyperparameters, env params, RNG keys) is replicated.  The
jitted programs are the same ones the single-device run compiles: XLA's SPMD partitioner splits them from
the input shardings and adds the collectives (the sums over envs, the replay sample's gather, the
protocol's "every case ended" test).  Sharding does not change what is computed, only where: results
agree with one device up to float summation order.

No-op switch: with one device (CPU by default, CI) or with ``ATTEND_JAX_SHARD=0`` in the environment,
every function here returns its input as it is, so single-device programs and numbers are unchanged.

Multi-host: call :func:`initialize_distributed` (the CLIs do it from ``--coordinator`` /
``--num-processes`` / ``--process-id`` or the ``ATTEND_JAX_COORDINATOR`` / ``ATTEND_JAX_NUM_PROCESSES``
/ ``ATTEND_JAX_PROCESS_ID`` variables) before anything else touches JAX; every process then runs the same
program on the same config, and the mesh spans all processes' devices.
"""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from attend_jax.config_schema import ConfigError

AXIS = "data"
"""Name of the mesh axis the batch is split along."""

SWITCH = "ATTEND_JAX_SHARD"
"""Environment variable: ``0`` keeps every array on the default device even with several devices."""

ENV_COORDINATOR = "ATTEND_JAX_COORDINATOR"  # host:port of process 0's coordinator service
ENV_NUM_PROCESSES = "ATTEND_JAX_NUM_PROCESSES"  # number of processes (usually one per host)
ENV_PROCESS_ID = "ATTEND_JAX_PROCESS_ID"  # this process's index, 0 .. num_processes - 1


class ParallelError(ConfigError):
    """A one-line user-facing error about the distributed setup (a ConfigError, so every CLI reports it as
    ``error: ...`` through :func:`attend_jax.cli.common.run_cli`)."""


def device_count() -> int:
    """Devices the batch is split over: ``jax.device_count()`` (all hosts), 1 when sharding is off."""
    if os.environ.get(SWITCH, "1") == "0":
        return 1
    return jax.device_count()


def enabled() -> bool:
    """True when there is more than one device to split over (and ``ATTEND_JAX_SHARD`` is not ``0``)."""
    return device_count() > 1


def mesh() -> Mesh:
    """The 1-D mesh over every device, axis :data:`AXIS`."""
    return Mesh(np.asarray(jax.devices()), (AXIS,))


def batch_sharding(axis: int = 0) -> NamedSharding:
    """Sharding that splits array axis ``axis`` over the mesh (other axes whole on every device)."""
    return NamedSharding(mesh(), PartitionSpec(*((None,) * axis), AXIS))


def replicated() -> NamedSharding:
    """Sharding with a full copy on every device."""
    return NamedSharding(mesh(), PartitionSpec())


def place(x: Any, sharding: NamedSharding) -> jax.Array:
    """``x`` laid out as ``sharding``.  One process: ``jax.device_put``.  Several: every process holds the
    same value (same seed, same config), and each builds the shards of its own devices from it."""
    if jax.process_count() == 1:
        return jax.device_put(x, sharding)
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):  # typed keys: place the raw key data
        return jax.random.wrap_key_data(place(jax.random.key_data(x), sharding), impl=jax.random.key_impl(x))
    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])


def shard_batch(tree: Any, axis: int = 0) -> Any:
    """Every leaf of ``tree`` split along ``axis`` (each leaf's size there must divide by the device count).
    No-op when :func:`enabled` is false."""
    if not enabled():
        return tree
    s = batch_sharding(axis)
    return jax.tree.map(lambda x: place(x, s), tree)


def replicate(tree: Any) -> Any:
    """Every leaf of ``tree`` copied to every device.  No-op when :func:`enabled` is false."""
    if not enabled():
        return tree
    s = replicated()
    return jax.tree.map(lambda x: place(x, s), tree)


def padded_size(n: int) -> int:
    """``n`` rounded up to a multiple of :func:`device_count`."""
    d = device_count()
    return -(-n // d) * d


def host_local(tree: Any) -> Any:
    """A tree whose every leaf numpy can read on this process: with several processes the sharded leaves
    are gathered from all of them; otherwise the tree as it is."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


def is_primary() -> bool:
    """True on process 0, the one that writes logs, configs, tables and exported policies (always True
    with one process)."""
    return jax.process_index() == 0


def describe() -> dict[str, Any]:
    """What the batch is split over: process count and index, devices (all hosts and local), platform."""
    return {
        "processes": jax.process_count(),
        "process_index": jax.process_index(),
        "devices": device_count(),
        "local_devices": jax.local_device_count(),
        "platform": jax.devices()[0].platform,
    }


# -- multi-host --------------------------------------------------------------------------------------------


def add_distributed_args(ap: Any) -> None:
    """The ``--coordinator`` / ``--num-processes`` / ``--process-id`` flags of a multi-host run."""
    g = ap.add_argument_group("multi-host (jax.distributed; docs/SCALING.md)")
    g.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help=f"process 0's address and a free port (env {ENV_COORDINATOR}); 'auto' detects "
                        "Slurm / Open MPI / TPU")
    g.add_argument("--num-processes", type=int, default=None, help=f"processes in the run (env {ENV_NUM_PROCESSES})")
    g.add_argument("--process-id", type=int, default=None, help=f"this process, 0-based (env {ENV_PROCESS_ID})")


def initialize_distributed(coordinator: str | None = None, num_processes: int | None = None,
                           process_id: int | None = None) -> bool:
    """Join a multi-process JAX run (``jax.distributed.initialize``) before any computation.

    Each argument left ``None`` falls back to its environment variable (:data:`ENV_COORDINATOR`,
    :data:`ENV_NUM_PROCESSES`, :data:`ENV_PROCESS_ID`).  No coordinator at all: nothing happens (single
    process) and False is returned.  ``coordinator="auto"``: JAX detects the cluster (Slurm, Open MPI, TPU
    pods).  Otherwise all three must be set.  Returns True when the distributed system was initialised."""
    env = os.environ
    coordinator = coordinator or env.get(ENV_COORDINATOR) or None
    if coordinator is None:
        return False
    if jax.distributed.is_initialized():  # a second train() in the same process
        return True
    if num_processes is None and env.get(ENV_NUM_PROCESSES):
        num_processes = _int_env(ENV_NUM_PROCESSES)
    if process_id is None and env.get(ENV_PROCESS_ID):
        process_id = _int_env(ENV_PROCESS_ID)
    if coordinator == "auto":
        jax.distributed.initialize()
        return True
    if num_processes is None or process_id is None:
        raise ParallelError(f"--coordinator {coordinator}: also give --num-processes and --process-id "
                            f"(or {ENV_NUM_PROCESSES} / {ENV_PROCESS_ID})")
    if num_processes < 1 or not 0 <= process_id < num_processes:
        raise ParallelError(f"--process-id {process_id}: must lie in 0..{num_processes - 1} (--num-processes)")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)
    return True


def _int_env(name: str) -> int:
    try:
        return int(os.environ[name])
    except ValueError:
        raise ParallelError(f"{name}={os.environ[name]!r}: not an integer") from None


# -- an independent-case batch (the protocol) ----------------------------------------------------------------


def shard_cases(tree: Any) -> Any:
    """``tree`` (every leaf with the same leading case axis of size K) padded to a multiple of the device
    count by repeating case 0, then split over the devices; drop the padding with :func:`take_cases`.
    No-op when :func:`enabled` is false."""
    if not enabled():
        return tree
    import jax.numpy as jnp

    n = jax.tree.leaves(tree)[0].shape[0]
    extra = padded_size(n) - n
    if extra:
        tree = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[:1], extra, axis=0)]), tree)
    return shard_batch(tree)


def take_cases(tree: Any, n: int) -> Any:
    """The first ``n`` cases of a :func:`shard_cases` result, readable on this process.  No-op when
    :func:`enabled` is false."""
    if not enabled():
        return tree
    return host_local(jax.tree.map(lambda x: x[:n], tree))
