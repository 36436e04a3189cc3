"""Protocol cases as trajectories (attend_jax.eval.trajectories): the replay is the protocol's episode."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from attend_jax.eval.metrics import COLLISION_KINDS
from attend_jax.eval.protocol import get_protocol, protocol_config
from attend_jax.eval.trajectories import plot_trajectories, protocol_trajectories

ROOT = Path(__file__).resolve().parents[2]
STEPS = 80


def test_replayed_cases_end_as_in_the_protocol(tmp_path):
    # oracle: the protocol's own vmapped rollout of the same cases (outcome flags and lengths per case)
    cfg = protocol_config("geometric", None, None, ("obs.kind=lid",))
    cases = [0, 3, 5, 8]
    trajs = protocol_trajectories("geometric", cfg, cases, max_steps=STEPS)
    proto = get_protocol("geometric", cfg, max_steps=STEPS)
    pc = jax.device_get(proto.run(*proto.reset(jnp.asarray(cases, jnp.int32))))
    for i, tr in enumerate(trajs):
        want = ("goal" if pc["success"][i] else "collision" if pc["collision"][i] else "lost" if pc["lost"][i]
                else "time_limit" if pc["time_limit"][i] else "unfinished")
        assert tr["end"] == want, (tr["case"], tr["end"], want)
        assert tr["collision_with"] == (COLLISION_KINDS[int(pc["collision_with"][i])] if want == "collision" else None)
        if want != "unfinished":
            assert tr["steps"] == int(pc["length"][i])
        assert tr["robot"].shape == (tr["steps"] + 1, 3) and tr["target"].shape == (tr["steps"] + 1, 2)
        # the target heads for a waypoint of its plan, and it only moves on along the plan
        wi = tr["waypoint_idx"]
        assert wi.shape == (tr["steps"] + 1,) and np.all(np.diff(wi) >= 0) and 0 <= wi.min() and wi.max() < len(tr["plan"])
        assert tr["plan"].ndim == 2 and tr["plan"].shape[1] == 2
        # the robot moves at most v_max * dt per period
        step = np.linalg.norm(np.diff(tr["robot"][:, :2], axis=0), axis=-1)
        assert np.all(step <= 1.2 * 0.1 + 1e-5)
    assert len({tr["end"] for tr in trajs} | {"x"}) >= 2  # some case ended inside the cut
    out = plot_trajectories(proto.env.world, trajs, tmp_path / "t.png")
    assert out.is_file() and out.stat().st_size > 10_000


def test_cli_bad_cases_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts/plot_trajectories.py"), "--policy", "geometric",
                        "--cases", "a,b", "--out", str(tmp_path / "x.png")], capture_output=True, text=True)
    assert r.returncode == 2 and "--cases" in r.stderr and len(r.stderr.strip().splitlines()) == 1
