"""Why the dwell-state students do not wait in their zone: two measurements on the TRAINING world (env1).

    python experiments/ddpg/dwell_diag.py labels --policy DIR --scenario talk [--beta 1.0] [--world W --first 10000]
                                                 [--set k=v ...]
    python experiments/ddpg/dwell_diag.py fit --scenario talk [--nets conv_small] [--updates 4000] [--set k=v ...]

``labels``: 128 envs of ``configs/<scenario>.yaml`` (its training world) for 600 steps, driven by the DWA with
probability ``--beta`` per step and by the student otherwise (as a DAgger iteration); prints, per true user
state, the student's squared error against the teacher's goal-velocity label, and, for the dwell state, the
mean label and student command by where the robot stands in the user's body frame (behind, in front, at the
left or right side spot) and by distance.

``fit``: the teacher alone drives 64 envs for 600 steps; a fresh actor of each ``--nets`` is fitted on the
first 52 envs' (observation, label) pairs and scored on the other 12: the error per state and at the side
spots, and its mean forward command there against the label's.  This asks whether one frame of the robot's
view can tell a dwell from a walk, apart from the DAgger data.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def _rollout(cfg, n_envs: int, steps: int, beta: float, apply=None, world: str | None = None, first: int | None = None):
    import jax
    import jax.numpy as jnp

    from attend_jax.env.env import make_env
    from attend_jax.reward.rewards import body_frame_position

    env, params = make_env(cfg, world=world)
    # the protocol's case convention (case i resets with key(i), its step t uses fold_in(key(i), t + 1)) where
    # ``first`` is given, so env2 runs only on tuning cases >= 10000; else keys drawn from key(5)
    keys = (jax.vmap(jax.random.key)(jnp.arange(first, first + n_envs)) if first is not None
            else jax.random.split(jax.random.key(5), n_envs))
    obs, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)

    @jax.jit
    def step(obs, st, k, t):
        lab = jax.vmap(lambda s: env.expert_action(s, params, "dwa_goal"))(st)
        act = jax.vmap(lambda s: env.expert_action(s, params, "dwa"))(st)
        stu = apply(obs) if apply is not None else jnp.zeros_like(act)
        if apply is not None:
            use = jax.random.uniform(jax.random.fold_in(k, 7), (n_envs,)) < beta
            act = jnp.where(use[:, None], act, stu)
        ks = (jax.vmap(lambda c: jax.random.fold_in(c, t + 1))(keys) if first is not None
              else jax.random.split(k, n_envs))
        nobs, nst, *_ = env.step_batch(ks, st, act, params)
        rel = jax.vmap(body_frame_position)(st.robot.pose, st.people.pos[:, 0], st.people.yaw[:, 0])
        return nobs, nst, (obs.astype(jnp.float16), lab, stu, st.target.user_state, rel)

    rec, k = [], jax.random.key(1)
    for t in range(steps):
        k, kk = jax.random.split(k)
        obs, st, r = step(obs, st, kk, t)
        rec.append(jax.device_get(r))
    return [np.stack([r[i] for r in rec], 1) for i in range(5)]  # each (E, T, ...)


def _bins(lab: np.ndarray, stu: np.ndarray, rel: np.ndarray) -> None:
    x, y = rel[:, 0], rel[:, 1]
    for name, sel in [("behind, |y| < 0.3 m", (x < -0.3) & (np.abs(y) < 0.3)),
                      ("in front, |y| < 0.3 m", (x > 0.3) & (np.abs(y) < 0.3)),
                      ("left side, y > 0.6 m", y > 0.6), ("right side, y < -0.6 m", y < -0.6)]:
        if sel.any():
            print(f"  {name:24s} n {sel.sum():6d}  label {lab[sel].mean(0).round(2)}  student {stu[sel].mean(0).round(2)}")
    d = np.hypot(x, y)
    th = np.degrees(np.abs(np.arctan2(y, x)))  # 0 in front of the user, 180 behind, either side
    for lo, hi in [(0, 30), (30, 60), (60, 120), (120, 150), (150, 181)]:
        sel = (th >= lo) & (th < hi)
        if sel.any():
            print(f"  bearing {lo}-{hi} deg n {sel.sum():6d}  mean distance {d[sel].mean():.2f} m  "
                  f"label {lab[sel].mean(0).round(2)}  student {stu[sel].mean(0).round(2)}")
    for lo, hi in [(0, 0.7), (0.7, 0.9), (0.9, 1.1), (1.1, 1.5)]:
        sel = (d >= lo) & (d < hi)
        if sel.any():
            print(f"  distance {lo}-{hi} m n {sel.sum():6d}  label v {lab[sel, 0].mean():+.2f}  student v {stu[sel, 0].mean():+.2f}")


def _fit(actor, o_tr, l_tr, updates: int, chunk: int = 500):
    """A fresh ``actor`` fitted by Adam (lr 1e-3, batch 256) on (o_tr, l_tr): its params and last mean loss."""
    import jax
    import jax.numpy as jnp
    import optax

    p = actor.init(jax.random.key(0), jnp.zeros((1, *o_tr.shape[1:])))
    opt = optax.adam(1e-3)

    @jax.jit
    def steps(p, o_state, key):
        def body(c, k):
            p, o = c
            idx = jax.random.randint(k, (256,), 0, o_tr.shape[0])
            loss, g = jax.value_and_grad(lambda q: jnp.mean(jnp.sum(
                (actor.apply(q, o_tr[idx].astype(jnp.float32)) - l_tr[idx]) ** 2, -1)))(p)
            u, o = opt.update(g, o, p)
            return (optax.apply_updates(p, u), o), loss

        (p, o_state), losses = jax.lax.scan(body, (p, o_state), jax.random.split(key, chunk))
        return p, o_state, losses.mean()

    o_state, key, loss = opt.init(p), jax.random.key(2), jnp.nan
    for _ in range(max(updates // chunk, 1)):
        key, kk = jax.random.split(key)
        p, o_state, loss = steps(p, o_state, kk)
    return p, loss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=["labels", "fit"])
    ap.add_argument("--policy", help="labels: the exported student")
    ap.add_argument("--scenario", default="talk", choices=["stand", "sit", "talk"])
    ap.add_argument("--beta", type=float, default=1.0, help="labels: probability that the teacher drives a step")
    ap.add_argument("--nets", default="conv_small", help="fit: comma-separated network names")
    ap.add_argument("--updates", type=int, default=4000, help="fit: Adam steps (batch 256, lr 1e-3)")
    ap.add_argument("--world", default=None, help="labels: a world file (default the config's training world)")
    ap.add_argument("--first", type=int, default=None,
                    help="labels: case ids first.. (protocol keys); required >= 10000 on env2")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    from attend_jax.config import load_config

    cfg = load_config(f"configs/{args.scenario}.yaml", args.set)
    dwell = {"stand": 1, "sit": 2, "talk": 3}[args.scenario]
    if args.mode == "labels":
        if not args.policy:
            sys.exit("error: labels needs --policy DIR")
        from attend_jax.policy_io.load import exported_actor

        _, apply = exported_actor(args.policy)
        if args.world and "env1" not in args.world and (args.first is None or args.first < 10_000):
            sys.exit("error: off the training world, labels runs only on tuning cases: --first >= 10000")
        _, lab, stu, us, rel = _rollout(cfg, 128, 600, args.beta, apply, args.world, args.first)
        lab, stu, us, rel = lab.reshape(-1, 2), stu.reshape(-1, 2), us.reshape(-1), rel.reshape(-1, 2)
        for s_ in np.unique(us):
            m = us == s_
            print(f"state {s_}: steps {m.sum()}, student squared error {((stu[m] - lab[m]) ** 2).sum(-1).mean():.3f}")
        m = us == dwell
        print(f"dwell state {dwell}, by the robot's place in the user's frame:")
        _bins(lab[m], stu[m], rel[m])
        return
    import jax.numpy as jnp

    from attend_jax.agents.networks import Actor, get_spec

    obs, lab, _, us, rel = _rollout(cfg, 64, 600, 1.0)
    shape = obs.shape[2:]
    o_tr, l_tr = jnp.asarray(obs[:52].reshape(-1, *shape)), jnp.asarray(lab[:52].reshape(-1, 2))
    o_te, l_te = obs[52:].reshape(-1, *shape), lab[52:].reshape(-1, 2)
    u_te, r_te = us[52:].reshape(-1), rel[52:].reshape(-1, 2)
    spot = (u_te == dwell) & (np.abs(r_te[:, 1]) > 0.6)
    print(f"train {o_tr.shape[0]} samples, test {o_te.shape[0]}, dwell-state test steps at a side spot {spot.sum()}")
    for net in args.nets.split(","):
        actor = Actor(get_spec(net, shape))
        t0 = time.perf_counter()
        p, loss = _fit(actor, o_tr, l_tr, args.updates)
        pred = np.concatenate([np.asarray(actor.apply(p, jnp.asarray(o_te[j:j + 2048]).astype(jnp.float32)))
                               for j in range(0, len(o_te), 2048)])
        err = ((pred - l_te) ** 2).sum(-1)
        per = {int(s_): round(float(err[u_te == s_].mean()), 3) for s_ in np.unique(u_te)}
        print(f"{net}: train loss {float(loss):.3f}, test error {err.mean():.3f} by state {per}; at the side spots "
              f"error {err[spot].mean():.3f}, forward command {pred[spot, 0].mean():+.3f} against the label's "
              f"{l_te[spot, 0].mean():+.3f} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
