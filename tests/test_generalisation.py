"""The generalisation section of ``deconav reproduce``: its job list, its report, a job run."""

from __future__ import annotations

import json
from pathlib import Path

from deconav.cli import main
from deconav.envs.scenario import load_scenario
from deconav.evaluation.generalisation_report import generalisation_section
from deconav.evaluation.jobs import run_jobs
from deconav.evaluation.paper_plan import (
    GENERALISATION_METHODS,
    GENERALISATION_SEED,
    GENERALISATION_SUITE,
    Layout,
)
from deconav.evaluation.reproduce import PROFILES, build_jobs, generalisation_jobs
from deconav.evaluation.stats import wilson_interval

SHIPPED = Path(__file__).resolve().parents[1] / "models" / "env1-static" / "ppo-s"


def test_every_row_runs_the_same_held_out_episodes_of_every_scenario(tmp_path):
    for profile in PROFILES.values():
        jobs = generalisation_jobs(profile, Layout(tmp_path), str(SHIPPED))
        assert len(jobs) == len(GENERALISATION_SUITE) * len(GENERALISATION_METHODS)
        for job in jobs:
            argv = list(job.argv)
            assert argv[0] == "eval" and "--json" in argv
            assert argv[argv.index("--episodes") + 1] == str(profile.held_out_episodes)
            assert argv[argv.index("--seed") + 1] == str(GENERALISATION_SEED)
        rows = {(j.argv[1], j.argv[2]) for j in jobs}
        for held in GENERALISATION_SUITE:
            for method in GENERALISATION_METHODS:
                ctrl = str(SHIPPED) if method == "generalist" else method
                assert (held.scenario, ctrl) in rows
    assert PROFILES["full"].held_out_episodes == 1000  # the bars' episodes
    # Without a generalist the planners still run; the reproduction's job names stay unique.
    planners = generalisation_jobs(PROFILES["smoke"], Layout(tmp_path), None)
    assert len(planners) == len(GENERALISATION_SUITE) * (len(GENERALISATION_METHODS) - 1)
    everything = build_jobs(PROFILES["full"], Layout(tmp_path), str(SHIPPED))
    assert len({j.name for j in everything}) == len(everything)


def test_floor20_far_starts_and_goals_are_ten_metres_apart():
    import numpy as np

    from deconav.envs.nav_env import DecoNavEnv

    far = load_scenario("floor20-far")
    assert far.world.episode.min_goal_distance == 10.0
    assert (
        far.world.grid.occupied.tolist()
        == load_scenario("floor20-static").world.grid.occupied.tolist()
    )
    env = DecoNavEnv(far)
    for seed in range(GENERALISATION_SEED, GENERALISATION_SEED + 30):
        _, info = env.reset(seed=seed)
        assert np.hypot(*(info["pose"][:2] - info["goal"][:2])) >= 10.0


def _write(layout: Layout, scenario: str, method: str, successes: int, n: int) -> None:
    path = layout.held_out_json(scenario, method, n)
    path.parent.mkdir(parents=True, exist_ok=True)
    summary = {"success_rate": successes / n, "success_ci95": list(wilson_interval(successes, n))}
    path.write_text(json.dumps(summary))


def test_report_gives_each_cell_and_says_where_the_generalist_loses(tmp_path):
    layout, n = Layout(tmp_path), 1000
    # Hand-picked counts: site-static below its bar (0.95) and clearly behind the baseline,
    # site-dynamic behind within the intervals but above its bar, env1-static ahead.
    counts = {"site-static": (900, 970), "site-dynamic": (880, 890), "env1-static": (990, 980)}
    for scenario, (gen, base) in counts.items():
        _write(layout, scenario, "generalist", gen, n)
        _write(layout, scenario, "astar-replan-known-plan", base, n)
    text = "\n".join(generalisation_section(layout, n, "models/sites/generalist"))
    lo, hi = wilson_interval(900, n)
    assert f"90.0 ({100 * lo:.1f} - {100 * hi:.1f})" in text
    assert (
        "| bar for the generalist | >= 95.0 | >= 85.0 | >= 95.0 | >= 95.0 | >= 85.0 | >= 80.0 | >= 90.0 |"
        in text
    )
    lines = {
        ln[2:].split(":")[0].split(" (")[0]: ln for ln in text.splitlines() if ln.startswith("- ")
    }
    assert "below its bar (90.0 % < 95.0 %)" in lines["site-static"]
    assert "clearly, the intervals apart" in lines["site-static"]
    assert "below its bar" not in lines["site-dynamic"]
    assert "within the intervals" in lines["site-dynamic"]
    assert "meets its bar" in lines["env1-static"]
    assert "not measured" in lines["floor20-far"]
    assert "--seed 1000000000" in text and "models/sites/generalist" in text
    # Without a generalist: its row says how to give one, and no verdicts are drawn.
    text = "\n".join(generalisation_section(layout, n, None))
    assert "--generalist DIR" in text and "Where the generalist loses" not in text


def test_a_generalisation_job_runs_a_shipped_model_on_held_out_floors(tmp_path):
    """Through the local backend, the model path as the generalist: two held-out site floors."""
    layout = Layout(tmp_path)
    jobs = [j for j in generalisation_jobs(PROFILES["smoke"], layout, str(SHIPPED))
            if j.argv[1] == "site-static" and j.argv[2] == str(SHIPPED)]  # fmt: skip
    assert len(jobs) == 1
    run_jobs(jobs, workers=1, echo=lambda _: None)
    s = json.loads(layout.held_out_json("site-static", "generalist", 2).read_text())
    assert s["episodes"] == 2 and s["seed"] == GENERALISATION_SEED
    assert s["controller"] == str(SHIPPED)


def test_reproduce_refuses_a_generalist_that_is_not_a_model(tmp_path, capsys):
    code = main(["reproduce", "--profile", "smoke", "--out", str(tmp_path / "r"),
                 "--generalist", str(tmp_path)])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "--generalist" in err and "model.pt" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r" / "jobs.sh").exists()
