"""Train brax's SAC or PPO on the attendant env and export the policy for scripts/evaluate.py.

    python scripts/train_brax.py --algo sac --config configs/walk.yaml --timesteps 1000000 --out DIR
        [--seed 0] [--set section.key=value ...] [--hp key=value ...]

brax's networks are MLPs over a vector, so ``obs.kind=lid`` is applied before the ``--set`` overrides (a
``--set obs.kind=...`` other than lid is an error).  ``--hp`` sets a brax setting of
attend_jax/agents/brax_baselines.py (SACSettings / PPOSettings: num_envs, batch_size, learning_rate, ...);
the discount is the config's train.gamma.  Writes DIR/policy.npz + policy.json (evaluate with
``python scripts/evaluate.py --policy DIR --trials 500 --json``), config.yaml, log.jsonl (brax's progress_fn)
and brax.json, and prints a JSON summary: timesteps, wall_s, compile_s (jax trace + lowering + XLA compile
time inside the run), final_eval_reward (brax's last in-training evaluation, deterministic, training world).
Bad input prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import json

from attend_jax.cli.common import run_cli  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", required=True, choices=["sac", "ppo"])
    ap.add_argument("--config", required=True, help="YAML config, e.g. configs/walk.yaml")
    ap.add_argument("--timesteps", type=int, required=True, help="env steps (brax rounds up to whole epochs)")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--seed", type=int, default=None, help="PRNG seed (default: the config's train.seed)")
    ap.add_argument("--set", action="append", default=[], metavar="section.key=value",
                    help="override a config value (repeatable)")
    ap.add_argument("--hp", action="append", default=[], metavar="key=value",
                    help="override a brax setting (repeatable; see SACSettings / PPOSettings)")
    args = ap.parse_args()

    def go() -> None:
        from attend_jax.agents.brax_baselines import parse_settings, train_brax
        from attend_jax.config import load_config

        settings = parse_settings(args.algo, args.hp)
        cfg = load_config(args.config, ["obs.kind=lid", *args.set])
        seed = cfg.train.seed if args.seed is None else args.seed
        run = train_brax(args.algo, cfg, args.out, args.timesteps, seed=seed, settings=settings)
        print(json.dumps(run.summary))

    run_cli(go)


if __name__ == "__main__":
    main()
