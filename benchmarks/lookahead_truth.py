"""Is the lookahead policy limited by its prediction? Give it the discs' true future instead.

    python benchmarks/lookahead_truth.py env2-dynamic RUN --episodes 1000

A policy trained with ``action_lookahead`` sees, for every action, how long the robot would stay
clear of the map and of the tracked discs moving on at constant velocity. This script runs the
same policy on the same seeded episodes twice: once as trained, and once with every lookahead
value computed against where the discs will really be (the scene's discs ignore the robot, so a
copy of the simulator stepped ahead gives their future exactly; every active disc counts, tracked
or not). Both halves of a ``lookahead_turnback`` observation get the true value. No robot has this
information: it is an upper bound on what a better predictor could give this policy, without
retraining. If success jumps, prediction is the bottleneck; if not, the policy's decisions are.
"""

from __future__ import annotations

import argparse
import copy
import json

import numpy as np
from numba import njit

from deconav.agents.policy import load_policy
from deconav.envs.core import COLLISION, RUNNING, SUCCESS, NavCore
from deconav.sim.kernels import clearance_at, unicycle_step

_STATE = ("pose", "vel", "steps", "rng", "disc_pos", "disc_vel", "disc_wp_idx", "disc_active",
          "disc_appear", "disc_speed")  # fmt: skip


@njit(cache=True)
def _survival_true(rows, pose, vel, actions, horizon, switch, dt, v_max, w_max, dv_max, dw_max,
                   clear, ox, oy, inv_res, collision_radius, fut, fut_active, disc_radius, out):  # fmt: skip
    """As ``lookahead.action_survival``, the discs at ``fut[t - 1, i]`` after t steps."""
    n_act = actions.shape[0]
    for k in range(rows.shape[0]):
        i = rows[k]
        for a in range(n_act):
            best = 0
            for j in range(n_act if switch else 1):
                c = (a + j) % n_act
                x, y, th, v, w = pose[i, 0], pose[i, 1], pose[i, 2], vel[i, 0], vel[i, 1]
                survived = 0
                for t in range(1, horizon + 1):
                    u = a if t == 1 else c
                    x, y, th, v, w = unicycle_step(x, y, th, v, w, actions[u, 0], actions[u, 1], dt,
                                               v_max, w_max, dv_max, dw_max)  # fmt: skip
                    gap = clearance_at(clear, ox, oy, inv_res, x, y)
                    for m in range(fut.shape[2]):
                        if fut_active[t - 1, i, m]:
                            d = np.hypot(x - fut[t - 1, i, m, 0], y - fut[t - 1, i, m, 1])
                            gap = min(gap, d - disc_radius[m])
                    if gap < collision_radius:
                        break
                    survived = t
                best = max(best, survived)
                if best == horizon or survived == 0:
                    break  # a first step that fails fails for every continuation
            out[k, a] = best / horizon


class TrueFutureCore(NavCore):
    """NavCore whose lookahead sees the discs' real future (a shadow simulator stepped ahead)."""

    def action_survival(self, rows: np.ndarray, seen: np.ndarray | None = None) -> np.ndarray:
        s, robot, cfg = self.sim, self.world.robot, self.config
        h = cfg.action_lookahead
        shadow = getattr(self, "_shadow", None)
        if shadow is None:
            shadow = self._shadow = copy.deepcopy(s)
        for name in _STATE:
            getattr(shadow, name)[...] = getattr(s, name)
        fut = np.empty((h, *s.disc_pos.shape))
        fut_active = np.empty((h, *s.disc_active.shape), dtype=bool)
        stay = np.zeros((len(s.pose), 2))
        for t in range(h):
            shadow.step(stay)  # the discs ignore the robot: its motion does not matter
            fut[t], fut_active[t] = shadow.disc_pos, shadow.disc_active
        n_act = len(self.action_table)
        true = np.empty((len(rows), n_act), dtype=np.float32)
        _survival_true(
            np.asarray(rows), s.pose, s.vel, self.action_table, h, cfg.lookahead_switch,
            self.world.episode.dt, robot.v_max, robot.w_max, s.dv_max, s.dw_max, s.clear_field,
            s.origin[0], s.origin[1], 1.0 / s.res, robot.collision_radius, fut, fut_active,
            s.disc_radius[0], true,
        )  # fmt: skip
        return np.tile(true, 1 + int(cfg.lookahead_turnback))


def run(scenario: str, controller: str, episodes: int, true_future: bool) -> dict:
    policy = load_policy(controller)
    cls = TrueFutureCore if true_future else NavCore
    core = cls(scenario, episodes, seed=list(range(episodes)), **policy.env_options())
    core.reset()
    running = np.ones(episodes, dtype=bool)
    outcome = np.zeros(episodes, dtype=np.int64)
    while running.any():
        out = core.step(policy.act_batch(core.obs))
        ended = running & (out["outcome"] != RUNNING)
        outcome[ended] = out["outcome"][ended]
        running &= ~ended
    return {
        "lookahead": "true future" if true_future else "as trained",
        "success_rate": float(np.mean(outcome == SUCCESS)),
        "collision_rate": float(np.mean(outcome == COLLISION)),
    }


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario")
    p.add_argument("controller", help="run directory or model file of a lookahead policy")
    p.add_argument("--episodes", type=int, default=1000)
    a = p.parse_args()
    rows = [run(a.scenario, a.controller, a.episodes, t) for t in (False, True)]
    print(json.dumps({"scenario": a.scenario, "controller": a.controller,
                      "episodes": a.episodes, "runs": rows}, indent=1))  # fmt: skip
