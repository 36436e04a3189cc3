"""The ``dwa:`` section of a config: knobs of the DWA attendant (:mod:`attend_jax.control.dwa`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DWAConfig:
    """Knobs of the DWA attendant (:mod:`attend_jax.control.dwa`), the non-learned teacher behind ``train.expert =
    dwa | dwa_goal``, ``scripts/evaluate.py --policy dwa`` and ``scripts/train_dagger.py``.  A controller's
    settings, not the env's: they do not enter the evaluation case list.  The defaults were chosen on the
    training world (env1) and on 200 cases of env2 before the protocol cases were set apart; ``plan_aware =
    false, model_predict = false`` is the plain constant-velocity DWA."""

    n_v: int = 7  # static: goal forward speeds, v_min .. v_max
    n_w: int = 9  # static: goal turn rates, -w_max .. w_max
    # static: periods a candidate is held (x env.dt).  20 (2 s) makes a better baseline (docs/RESULTS.md) but a
    # worse teacher: its DAgger student reached far fewer goals, so the default stays 12 (1.2 s)
    horizon_steps: int = 12
    acc_v: float = 1.5  # m/s^2, acceleration with which a candidate approaches its goal speed
    acc_w: float = 3.0  # rad/s^2, the same for the turn rate
    v_min: float = -0.3  # m/s, slowest (backwards) command allowed
    w_pos: float = 1.0  # 1/m^2, position cost weight
    w_heading: float = 0.3  # 1/rad, heading cost weight
    w_clear: float = 40.0  # 1/m^2, clearance barrier weight
    margin_m: float = 0.25  # m, disc clearance below which the barrier acts (others, walls, discs)
    target_margin_m: float = 0.25  # m, the same for the target
    w_collide: float = 1000.0  # cost of a predicted overlap (per step, time-discounted)
    w_visible: float = 20.0  # cost per step of the target outside the window
    w_acc: float = 0.3  # weight of the reward's acceleration terms (1)-(2)
    # m, the walking spot lies this far behind the target, and walk_side_m to its side (the prior's lobe is at
    # (-0.2, +-0.7)).  Straight behind (0.9, 0) the teacher scores as well as beside the user, and its DAgger
    # students do much better: a student sees one frame of the people and not the crowd model the teacher
    # predicts with, and from straight behind it has room when the user stops or turns.  The paper's companion
    # position (beside the user) is the reward's prior, which the robot then meets less often
    walk_behind_m: float = 0.9
    walk_side_m: float = 0.0  # m
    # m, the standing user's spot: stand_behind_m behind it and stand_side_m to its side (its body frame).  The
    # default lies inside the companion prior's lobe (-0.2, +-0.7), the standing zone, and off the line the user
    # walks on when the dwell ends; (0.9, 0.0) is the walking spot.  On 100 tuning cases (env2, seeds 10000..)
    # the DWA spent 77 % of the standing time in the zone, against 1 % at the walking spot, for 85 against 87 goals
    stand_behind_m: float = 0.3
    stand_side_m: float = 0.8
    lead_s: float = 0.3  # s, the walking spot leads the target by this much of its velocity
    moving_mps: float = 0.3  # m/s, above this target speed its frame follows its velocity, else its body yaw
    # static: predict the target along its plan (the next waypoints, up to its next dwell, at
    # max(speed, desired speed)) instead of at constant velocity.  Privileged like the rest: the plan is the
    # scenario's.  Constant velocity misses every turn at a waypoint, and a turn towards the robot's side
    # walks the target into the robot (most of the constant-velocity teacher's target collisions)
    plan_aware: bool = True
    # static: predict the people by rolling the simulator's own crowd model forward (the social force and
    # the target's scenario machine, attend_jax.sim.step.people_step, with the robot driving on at its current
    # command) instead of the plan / constant-velocity guesses above.  The most privileged teacher: it sees
    # a walker's push on the target coming
    model_predict: bool = True
    lead_steps: int = 3  # static: periods, lead_s for model_predict
    # static (with plan_aware): where the side spot is blocked by a wall or a static disc (a robot disc
    # there would keep less than spot_clear_m), take the other side, else fall in behind_m behind the target
    # (walking / standing), as an attendant does in a narrow passage
    fall_behind: bool = True
    spot_clear_m: float = 0.1  # m
    behind_m: float = 0.9  # m, the spot behind the target in a narrow passage
    # m.  Which of the two side spots (sitting +-45 deg, talking +-90 deg, a walking side offset) the teacher
    # heads for: the nearer one, except when their distances from the robot differ by less than side_tie_m;
    # then the one further to the robot's left (in the robot's frame).  0 is the nearer one always.  From
    # straight behind or in front of the user the two are equally near, and a student imitating the nearer
    # one learns the average of the two labels: it stays on the user's axis, in the path the user walks on
    # after the dwell.  A margin makes the label a function that one frame of the robot's view decides
    side_tie_m: float = 0.5
    # deg (plan-aware).  Sitting / talking: when the dwell ends the user turns from its facing towards its next
    # waypoint as it walks off, sweeping through the side spot on that side; a side spot whose bearing from the
    # user lies inside that turn, widened by walk_on_sweep_deg, counts as blocked and the teacher waits on the
    # other side.  Turns over walk_on_sweep_max_deg (either way round) block neither.  0 is off: the teacher
    # then stands where it arrived, which is often in the user's way.  On 100 tuning cases the DWA reached 91
    # sitting goals with 0 collisions with the user at 15 deg, against 71 and 19 with it off
    walk_on_sweep_deg: float = 15.0
    walk_on_sweep_max_deg: float = 160.0  # deg
    # deg (plan-aware).  Standing / sitting / talking: the way round the user to its side spot.  A robot whose bearing from
    # the user differs from the spot's by more than orbit_lead_deg aims (position term) at the point
    # orbit_lead_deg further round from its own bearing, towards the spot the shorter way, at the spot's
    # distance from the user: a carrot that leads it round on that circle.  Without it the teacher, straight
    # behind a talking user, finds no candidate of its horizon that reaches the side without closing on the user
    # (or behind a standing one, short of the standing spot) and stays there, which is where its students wait
    # and where the user walks into them when the dwell ends.
    # 0 is off: the spot itself, from everywhere
    orbit_lead_deg: float = 0.0
