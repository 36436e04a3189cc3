"""Evaluate a policy or baseline on TUNING cases only: env2 cases with seeds >= 10,000 (or env1).

    python experiments/ddpg/tune_eval.py --policy DIR|dwa [--first 10000] [--trials 100] [--world env1] \
        [--config configs/walk.yaml] [--set k=v ...]

Same machinery as scripts/evaluate.py (attend_jax.eval.protocol: the designated route, one episode per case),
but the case ids start at ``--first`` so that the protocol's cases 0..499 are never looked at while tuning.
Prints one JSON line: goal / collision / lost / time_limit, avg reward terms, preferred-zone fraction.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--config", default=None)
    ap.add_argument("--scenario", default=None)
    ap.add_argument("--world", default=None, help="default: the config's env.test_world (env2)")
    ap.add_argument("--first", type=int, default=10_000, help="first case id (>= 10000 on env2)")
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    import jax.numpy as jnp

    from attend_jax.eval.protocol import get_protocol, protocol_config

    world = args.world
    if world in ("env1", "env2", "env3"):
        world = f"configs/worlds/{world}.yaml"
    if (world is None or "env2" in world) and args.first < 10_000:
        sys.exit("error: --first must be >= 10000 on env2 (cases 0..499 are the protocol's)")
    sets = tuple(args.set)
    cfg = protocol_config(args.policy, args.config, args.scenario, sets)
    t0 = time.perf_counter()
    proto = get_protocol(args.policy, cfg, world)
    per_case = proto.run(*proto.reset(jnp.arange(args.first, args.first + args.trials, dtype=jnp.int32)))
    rep = proto.report(per_case)
    keep = {k: rep[k] for k in ("scenario", "world", "trials", "goal", "collision", "lost", "time_limit",
                                "avg_duration_all_s", "avg_reward", "preferred_zone_frac",
                                "preferred_zone_frac_by_state", "collision_with", "failures_by_phase")}
    keep["first_case"] = args.first
    keep["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps({"policy": args.policy, **keep}))


if __name__ == "__main__":
    main()
