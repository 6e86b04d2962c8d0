"""What a tracker model loses to the lidar tracker, part by part (docs/deploy.md, "Why the fit").

    python benchmarks/tracker_ablation.py [--model models/env2-dynamic/ppo-sca-lookahead-tracker]
                                          [--episodes 200] [--seed 0] [--errors]

``deconav eval`` of one model trained on the tracker (``obstacle_source: tracker``), its
scenario, the same seeds, with the tracker's output replaced after every scan by:

* ``tracker``: nothing replaced (``deconav eval`` itself);
* ``true-velocity`` / ``true-position`` / ``true-state``: each track's velocity, position or
  both taken from the true disc nearest it (within 0.3 m);
* ``visible-now`` / ``visible-10``: the true discs that some ray of the model's scan hits now
  (or hit within the last 10 scans), nothing else: a perfect tracker that keeps what it saw;
* ``truth``: the true discs within range, occlusion ignored (``obstacle_source: truth``).

One JSON line per variant, then one for all, with the tracker's errors: for every true disc
within 1.5 m of its robot at every step, the nearest track's position and velocity error (90th
percentiles), by the rays that hit the disc (0: hidden or between rays, a track coasting), and
the share of the reported tracks 0.3 m or more from every true disc (``stray_tracks``: on a
site, mostly clutter the known plan lacks); ``--errors``: those alone. A diagnosis, not a
feature: it swaps the arrays of ``NavCore.trackers``
(:class:`~deconav.envs.tracking.TrackerBatch`) after each update.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from deconav.envs import core as core_module
from deconav.envs.core import SUCCESS
from deconav.envs.episodes import run_seeded_episodes
from deconav.evaluation.rollout import load_checked_policy

VARIANTS = ("tracker", "true-velocity", "true-position", "true-state", "visible-now",
            "visible-10", "truth")  # fmt: skip
_track = core_module.NavCore._track


def _snap(core, rows, position: bool, velocity: bool) -> None:
    """Each track's position and/or velocity from the true disc nearest it (within 0.3 m)."""
    tb, s = core.trackers, core.sim
    for i in rows:
        for q in np.flatnonzero(tb.disc_active[i]):
            d = np.hypot(*(s.disc_pos[i] - tb.disc_pos[i, q]).T)
            d[~s.disc_active[i]] = np.inf
            if len(d) and d.min() < 0.3:
                j = int(d.argmin())
                if position:
                    tb.disc_pos[i, q] = s.disc_pos[i, j]
                if velocity:
                    tb.disc_vel[i, q] = s.disc_vel[i, j]


def _returns(s, i: int, r_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Environment ``i``'s returns (rays reading less than ``r_max``) in the world frame."""
    beams = s.ranges.shape[1]
    angle = s.pose[i, 2] + np.arange(beams) * (2 * math.pi / beams)
    hit = s.ranges[i] < r_max
    r = s.ranges[i, hit].astype(np.float64)
    return s.pose[i, 0] + r * np.cos(angle[hit]), s.pose[i, 1] + r * np.sin(angle[hit])


def _visible(core, rows, new_episode: bool, memory: int) -> None:
    """The true discs some ray hit within the last ``memory`` scans, as the tracker's output."""
    tb, s = core.trackers, core.sim
    m = s.disc_pos.shape[1]
    if getattr(core, "_last_hit", None) is None:
        core._last_hit = np.full((core.num_envs, m), -(10**9))
    if new_episode:
        core._last_hit[rows] = -(10**9)
    r_max = core.world.lidar.range_max
    for i in rows:
        px, py = _returns(s, i, r_max)
        for j in range(m):
            if s.disc_active[i, j] and len(px):
                near = np.hypot(px - s.disc_pos[i, j, 0], py - s.disc_pos[i, j, 1]).min()
                if near < s.disc_radius[i, j] + 0.03:
                    core._last_hit[i, j] = s.steps[i]
    tb.disc_pos, tb.disc_vel, tb.disc_radius = s.disc_pos.copy(), s.disc_vel.copy(), s.disc_radius
    tb.disc_active = s.disc_active & ((s.steps[:, None] - core._last_hit) <= memory)


def _rays_on(s, i: int, j: int, r_max: float) -> int:
    """How many of environment ``i``'s rays return from its disc ``j``."""
    px, py = _returns(s, i, r_max)
    on = np.hypot(px - s.disc_pos[i, j, 0], py - s.disc_pos[i, j, 1]) < s.disc_radius[i, j] + 0.02
    return int(np.sum(on))


def _errors(core, rows, out: list, strays: list) -> None:
    """Per true disc within 1.5 m of its robot: the rays on it, and the position and velocity
    error of the nearest track within 0.3 m (NaN: no track); per environment, its reported
    tracks and those 0.3 m or more from every true disc."""
    tb, s, r_max = core.trackers, core.sim, core.world.lidar.range_max
    for i in rows:
        mine = tb.disc_pos[i, tb.disc_active[i]]
        true = s.disc_pos[i, s.disc_active[i]]
        near = np.hypot(*(mine[:, None] - true[None]).transpose(2, 0, 1))
        strays.append((len(mine), int(np.sum(near.min(axis=1, initial=np.inf) >= 0.3))))
        for j in np.flatnonzero(s.disc_active[i]):
            if np.hypot(*(s.disc_pos[i, j] - s.pose[i, :2])) - s.disc_radius[i, j] > 1.5:
                continue
            d = np.hypot(*(tb.disc_pos[i] - s.disc_pos[i, j]).T)
            d[~tb.disc_active[i]] = np.inf
            q = int(d.argmin()) if len(d) else -1
            pos = vel = math.nan
            if q >= 0 and d[q] < 0.3:
                pos, vel = d[q], float(np.hypot(*(tb.disc_vel[i, q] - s.disc_vel[i, j])))
            out.append((_rays_on(s, i, j, r_max), pos, vel))


def _error_summary(samples: list) -> dict:
    a = np.array(samples, dtype=np.float64).reshape(-1, 3)
    out = {"samples": len(a), "untracked": round(float(np.mean(np.isnan(a[:, 1]))), 3)}
    for name, keep in (("all", a[:, 0] >= 0), ("0 rays", a[:, 0] == 0),
                       ("1 ray", a[:, 0] == 1), ("2+ rays", a[:, 0] >= 2)):  # fmt: skip
        t = a[keep & ~np.isnan(a[:, 1])]
        if len(t):
            out[name] = {"share": round(len(t) / len(a), 3),
                         "pos_p90_m": round(float(np.percentile(t[:, 1], 90)), 3),
                         "vel_p90_mps": round(float(np.percentile(t[:, 2], 90)), 3)}  # fmt: skip
    return out


def _replaced(variant: str, errors: list | None = None, strays: list | None = None):
    def track(self, rows, new_episode=False):
        _track(self, rows, new_episode)
        if self.trackers is None:
            return
        if variant == "tracker":
            if errors is not None:
                _errors(self, rows, errors, strays)
            return
        if variant.startswith("true-"):
            part = variant.removeprefix("true-")
            _snap(self, rows, part in ("position", "state"), part in ("velocity", "state"))
        else:
            _visible(self, rows, new_episode, 0 if variant == "visible-now" else 10)

    return track


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="models/env2-dynamic/ppo-sca-lookahead-tracker")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--errors", action="store_true", help="the tracker's errors only")
    args = p.parse_args()
    policy = load_checked_policy(args.model)
    scenario = policy.scenario
    seeds = range(args.seed, args.seed + args.episodes)
    rows, errors, strays = [], [], []
    for variant in ("tracker",) if args.errors else VARIANTS:
        core_module.NavCore._track = _replaced(variant, errors, strays)
        options = dict(policy.env_options())
        if variant == "truth":
            options["obstacle_source"] = "truth"
        batch = run_seeded_episodes(scenario, policy.act_batch, seeds, 256, **options)
        row = {"variant": variant, "success": float(np.mean(batch.outcome == SUCCESS))}
        print(json.dumps(row), flush=True)
        rows.append(row)
    core_module.NavCore._track = _track
    summary = {"model": args.model, "episodes": args.episodes, "rows": rows}
    summary["errors"] = _error_summary(errors)
    tracks, stray = np.sum(np.array(strays, dtype=np.int64).reshape(-1, 2), axis=0)
    summary["stray_tracks"] = round(float(stray / max(tracks, 1)), 3)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
