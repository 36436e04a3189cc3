"""Test-session setup: XLA compile time, which is most of the suite's wall time.

Most tests compile the environment's programs (reset, step, the protocol's rollout) and run them briefly, so
the suite is bound by XLA compiling on the CPU, not by running.  Two settings cut it:

1. **A persistent compilation cache shared by the pytest workers.**  Several test files compile the same
   program in different processes: each file keeps its own ``functools.cache`` of jitted functions, and
   ``pytest -n 2`` runs two worker processes.  JAX's persistent cache stores each compiled executable on disk,
   keyed by the program, the compile options and the jax/jaxlib release, so a second compile of the same
   program becomes a file read (an env reset + step: 20 s -> 4 s here).  A stale entry cannot be hit: a
   changed program has a different key.  Entries are written without a lock (JAX's default, unbounded cache):
   an entry the other worker reads while it is half written fails to load, and JAX warns and compiles
   instead.  Where: ``$JAX_COMPILATION_CACHE_DIR`` when it is set, else
   ``.pytest_cache/jax`` in the repository (git-ignored; delete it to start cold).
2. **LLVM at -O1 for the tests** (``--xla_backend_optimization_level=1``; XLA's CPU default is higher).
   Measured on the 2-core CI-class machine, an env reset + step (``obs.kind=lid``): compile 19.0 s at the
   default against 11.7 s at 1, and 200 single-env steps 0.24 s against 0.27 s; the learner's update rate
   is unchanged (33k against 35k samples/s at batch 256, ``scripts/bench_learner.py --json --batches 256``).
   But the batched LDM env step runs 25 % slower at 1 (18.9k against 14.1k env-steps/s at B = 1024, compile
   22.1 s against 14.7 s; ``scripts/bench_obs.py --json --kinds ldm --sizes 1024``), so this is a setting
   for compile-bound runs like the tests, not for training.  The HLO (fusion, layouts) is the same; only the
   machine code differs, so results agree to float32 rounding (the raycast parity test holds its 1e-4 m at
   both).  Level 0 was not taken: it moves raycast ranges by 1.6e-4 m, past that test's tolerance.  The
   scripts and the library keep XLA's default, so published figures are unchanged.

``ATTEND_TEST_JAX_CACHE=0`` switches the cache off; ``ATTEND_TEST_XLA_OPT=default`` keeps XLA's default
optimisation level (run the suite so before trusting a numerics change at the last bit).  Both settings are
exported through the environment, so the scripts the CLI tests run in subprocesses share them.
"""

from __future__ import annotations

import os
from pathlib import Path

_MIN_COMPILE_S = 1.0  # s, programs that compile faster than this are not worth a file (JAX's default)
_TEST_OPT_LEVEL = "1"  # LLVM optimisation level of the tests' XLA CPU code (see above)

_level = os.environ.get("ATTEND_TEST_XLA_OPT", _TEST_OPT_LEVEL)
_flags = os.environ.get("XLA_FLAGS", "")
if _level != "default" and "xla_backend_optimization_level" not in _flags:  # an explicit XLA_FLAGS choice wins
    os.environ["XLA_FLAGS"] = f"{_flags} --xla_backend_optimization_level={_level}".strip()

if os.environ.get("ATTEND_TEST_JAX_CACHE", "1") != "0":
    _dir = os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                                 str(Path(__file__).resolve().parent.parent / ".pytest_cache" / "jax"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(_MIN_COMPILE_S))
    import jax

    jax.config.update("jax_compilation_cache_dir", _dir)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", _MIN_COMPILE_S)
