"""``deconav reproduce``: the paper's experiments as one job list, then one report.

What runs (every command is an ordinary ``deconav`` command, printed in the report beside the
numbers it produced, and saved as ``DIR/jobs.sh`` for other backends):

- training, over the profile's seeds: PPO, PPO-S, PPO-SC, PPO-SA on env1-static and env1-dynamic
  (Fig. 8-10), DDPG on env1-static and env2-static (Fig. 11-12, Table I), PPO-S and PPO-SCA on
  env2-static (Fig. 12, Table I: PPO-SCA is our best variant there), PPO-SA on env2-dynamic;
- evaluation of every run on the held-out suite (suite seed 0, disjoint from the training
  evaluation seeds), and of A*, RRT-Connect, RRT*, RRT on both static scenarios and replanning A*
  on both dynamic ones; a 50-episode suite on env2-static mirrors Table I;
- evaluation of the shipped models that go beyond the paper on the dynamic scenes (obstacle
  tracks and the action lookahead in the observation; ``SHIPPED``), when the checkout has them;
- one trajectory picture per method;
- the generalisation suite (issue 23, ``GENERALISATION_SUITE``): the generalist model (``--generalist
  DIR``, default ``models/sites/generalist`` when the checkout has it), A* with the tracker and
  replanning A*, each on the known plan and on the true map, on the same held-out episodes of
  site-static, site-dynamic, the paper's four rooms and floor20-far.

Profiles: ``full`` (the budgets our measurements need, hours), ``quick`` (same code path, fewer
steps, under 15 minutes on 2 cores) and ``smoke`` (tiny budgets for CI: checks the report is
complete, its numbers mean nothing). Completed jobs are reused, interrupted training resumes.
"""

from __future__ import annotations

import json
import time
from fnmatch import fnmatch
from pathlib import Path

from deconav.errors import DecoNavError
from deconav.evaluation.jobs import Backend, Job, as_shell, eval_job, run_jobs
from deconav.evaluation.paper_plan import (
    GENERALISATION_METHODS,
    GENERALISATION_SEED,
    GENERALISATION_SUITE,
    GENERALIST_MODEL,
    PICTURES,
    PLANNERS,
    PROFILES,
    SHIPPED,
    TRAINING,
    Layout,
    Profile,
    shipped_models,
)
from deconav.evaluation.paper_report import write_paper_report


def _overrides(profile: Profile, scenario: str, algo: str) -> tuple[str, ...]:
    sets = []
    for (sc, al), fields in profile.overrides.items():
        if fnmatch(scenario, sc) and fnmatch(algo, al):
            sets.extend(fields)
    return tuple(sets)


def build_jobs(profile: Profile, layout: Layout, generalist: str | Path | None = None) -> list[Job]:
    """Every job of the reproduction, in dependency order (training, then evaluations);
    ``generalist``: the model directory of the generalisation rows (None: none evaluated)."""
    jobs: list[Job] = []
    for scenario, algos in TRAINING.items():
        for algo in algos:
            for seed in profile.seeds:
                out = layout.run(scenario, algo, seed)
                ddpg = algo == "ddpg"
                steps = (profile.ddpg_steps if ddpg else profile.steps)[scenario]
                sets = [f"eval_every={profile.eval_every}",
                        f"eval_episodes={profile.eval_episodes}", "tensorboard=false",
                        *_overrides(profile, scenario, algo)]  # fmt: skip
                argv = ["train", scenario, "--algo", algo, "--steps", str(steps),
                        "--seed", str(seed), "--out", str(out), "--quiet"]  # fmt: skip
                for s in sets:
                    argv += ["--set", s]
                jobs.append(Job(f"train/{scenario}/{algo}/s{seed}", tuple(argv), str(out),
                                resume_argv=("train", "--resume", str(out), "--quiet"),
                                cost=steps * (20 if ddpg else 1)))  # fmt: skip
    for scenario, method, controller in _methods(profile, layout):
        for episodes in _suites(profile, scenario):
            path = layout.eval_json(scenario, method, episodes)
            argv = ("eval", scenario, controller, "--episodes", str(episodes), "--seed", "0",
                    "--json")  # fmt: skip
            jobs.append(Job(f"eval/{scenario}/{method}/{episodes}", argv,
                            str(path.with_suffix("")), stdout_to=str(path),
                            cost=episodes * 100))  # fmt: skip
    for scenario, methods in PICTURES.items():
        for method in methods:
            controller = str(layout.run(scenario, method, profile.seeds[0]))
            if method in PLANNERS.get(scenario, ()):
                controller = method
            pic = layout.picture(scenario, method)
            argv = ("render", scenario, controller, "--seed", "1", "--out", str(pic))
            jobs.append(Job(f"picture/{scenario}/{method}", argv, str(pic.with_suffix(""))))
    return jobs + generalisation_jobs(profile, layout, generalist)


def generalisation_jobs(
    profile: Profile, layout: Layout, generalist: str | Path | None = None
) -> list[Job]:
    """The generalisation suite's evaluations: every method on every scenario of
    ``GENERALISATION_SUITE``, the same ``profile.held_out_episodes`` episodes from seed
    ``GENERALISATION_SEED``; the generalist row only with a ``generalist`` model directory."""
    jobs = []
    episodes = profile.held_out_episodes
    for held in GENERALISATION_SUITE:
        for method in GENERALISATION_METHODS:
            controller = method if method != "generalist" else generalist
            if controller is None:
                continue
            result = layout.held_out_json(held.scenario, method, episodes)
            name = f"generalisation/{held.scenario}/{method}/{episodes}"
            jobs.append(eval_job(name, held.scenario, str(controller), episodes, result,
                                 seed=GENERALISATION_SEED))  # fmt: skip
    return jobs


def default_generalist() -> Path | None:
    """The checkout's generalist model directory, if it has one."""
    return GENERALIST_MODEL if (GENERALIST_MODEL / "model.pt").is_file() else None


def check_generalist(path: str | Path) -> Path:
    """``path`` if it is a model directory (``model.pt`` inside), else a one-line error."""
    path = Path(path)
    if not (path / "model.pt").is_file():
        raise DecoNavError(f"--generalist {path}: not a model directory (no model.pt in it)")
    return path


def _suites(profile: Profile, scenario: str) -> tuple[int, ...]:
    if scenario == "env2-static":
        return (profile.table_episodes, profile.episodes)
    return (profile.episodes,)


def _methods(profile: Profile, layout: Layout):
    """``(scenario, method name, controller argument)`` of every evaluation."""
    for scenario, algos in TRAINING.items():
        for algo in algos:
            for seed in profile.seeds:
                yield scenario, f"{algo}-s{seed}", str(layout.run(scenario, algo, seed))
    for scenario, planners in PLANNERS.items():
        for planner in planners:
            yield scenario, planner, planner
    for scenario in SHIPPED:
        for _, method, path in shipped_models(scenario):
            yield scenario, method, str(path)


def reproduce(
    profile_name: str,
    out: str | Path,
    workers: int = 2,
    echo=print,
    backend: Backend | None = None,
    generalist: str | Path | None = None,
) -> Path:
    """Run (or reuse) every job of the profile and write ``out/report.md``, on ``backend``
    (default: ``workers`` local processes; ``backends.make_backend`` gives the others).
    ``generalist``: the model directory of the generalisation section (None: the checkout's
    ``models/sites/generalist`` if it has one, else the section has the planners only)."""
    profile = PROFILES[profile_name]
    generalist = check_generalist(generalist) if generalist is not None else default_generalist()
    layout = Layout(Path(out))
    layout.root.mkdir(parents=True, exist_ok=True)
    jobs = build_jobs(profile, layout, generalist)
    workers = backend.slots if backend is not None else workers
    (layout.root / "jobs.sh").write_text(as_shell(jobs))
    echo(f"{len(jobs)} jobs ({profile.name} profile), {workers} at a time; list in "
         f"{layout.root / 'jobs.sh'}")  # fmt: skip
    t0 = time.perf_counter()
    run_jobs(jobs, workers=workers, echo=echo, backend=backend)
    wall = time.perf_counter() - t0
    timing = layout.root / "wall_clock.json"
    previous = json.loads(timing.read_text()) if timing.is_file() else {"sessions": []}
    previous["sessions"].append({"profile": profile.name, "wall_time_s": wall, "workers": workers})
    timing.write_text(json.dumps(previous, indent=1))
    report = write_paper_report(profile, layout, generalist)
    echo(f"{report}: written ({wall:.0f} s this session)")
    return report
