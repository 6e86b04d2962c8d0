"""The reproduction pipeline: job runner, curve aggregation, and the report of a smoke run."""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from deconav.cli import main
from deconav.errors import DecoNavError
from deconav.evaluation.curves import aggregate
from deconav.evaluation.jobs import DONE_MARK, Job, as_shell, run_jobs
from deconav.evaluation.reproduce import PROFILES, Layout, build_jobs


def test_jobs_run_once_and_are_reused(tmp_path):
    out = tmp_path / "astar.json"
    job = Job("eval/astar", ("eval", "env1-static", "astar", "--episodes", "2", "--json"),
              str(tmp_path / "astar"), stdout_to=str(out))  # fmt: skip
    times = run_jobs([job], workers=1, echo=lambda _: None)
    assert set(times) == {"eval/astar"}
    assert json.loads(out.read_text())["episodes"] == 2
    assert (tmp_path / "astar" / DONE_MARK).is_file()
    assert run_jobs([job], workers=1, echo=lambda _: None) == {}  # done: reused
    assert "deconav eval env1-static astar --episodes 2 --json > " in as_shell([job])


def test_failing_job_names_itself_and_its_log(tmp_path):
    job = Job("eval/bad", ("eval", "no-such-scenario", "astar"), str(tmp_path / "bad"),
              stdout_to=str(tmp_path / "bad.json"))  # fmt: skip
    with pytest.raises(DecoNavError, match=r"eval/bad: failed \(exit 2\); see .*job.log"):
        run_jobs([job], workers=1, echo=lambda _: None)
    assert "no-such-scenario" in (tmp_path / "bad" / "job.log").read_text()
    assert not (tmp_path / "bad.json").exists()  # no half-written result is left to reuse


def test_interrupted_training_job_resumes(tmp_path):
    run = tmp_path / "run"
    job = Job(
        "train", ("train", "env1-static"), str(run), resume_argv=("train", "--resume", str(run))
    )
    assert job.command()[3:] == ["train", "env1-static"]
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")
    assert job.command()[3:] == ["train", "--resume", str(run)]
    assert job.command()[0] == sys.executable


def test_every_profile_builds_unique_jobs_with_every_method(tmp_path):
    for name, profile in PROFILES.items():
        jobs = build_jobs(profile, Layout(tmp_path / name))
        assert len({j.name for j in jobs}) == len(jobs)
        names = " ".join(j.name for j in jobs)
        for method in ("ppo", "ppo-s", "ppo-sc", "ppo-sa", "ppo-sca", "ddpg", "astar",
                       "rrt-connect", "rrt-star", "rrt", "astar-replan"):  # fmt: skip
            assert f"/{method}/" in names or f"/{method}-s0/" in names, (name, method)
    full = build_jobs(PROFILES["full"], Layout(tmp_path / "f"))
    table = [j for j in full if j.name.startswith("eval/env2-static/") and j.name.endswith("/50")]
    assert len(table) >= 7  # Table I: every method on the paper's 50 trials


def _metrics(path: Path, steps, values) -> Path:
    path.mkdir(parents=True)
    rows = ["global_step,eval_success_rate"] + [
        f"{s},{v}" for s, v in zip(steps, values, strict=True)
    ]
    (path / "metrics.csv").write_text("\n".join(rows) + "\n")
    return path


def test_curves_align_runs_and_average_them(tmp_path):
    a = _metrics(tmp_path / "a", [0, 100, 200], [0.0, 0.5, 1.0])
    b = _metrics(tmp_path / "b", [0, 50, 150], [0.0, 0.5, 1.0])  # stops earlier, other steps
    c = aggregate([a, b], "eval_success_rate", points=4)
    np.testing.assert_allclose(c.steps, [0, 50, 100, 150])
    np.testing.assert_allclose(c.per_seed[0], [0.0, 0.25, 0.5, 0.75])
    np.testing.assert_allclose(c.per_seed[1], [0.0, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(c.mean, [0.0, 0.375, 0.625, 0.875])
    np.testing.assert_allclose(c.low, c.per_seed.min(axis=0))  # two seeds: min-max band
    three = aggregate([a, b, _metrics(tmp_path / "c", [0, 150], [0.0, 0.0])], "eval_success_rate")
    assert (three.low <= three.mean + 1e-12).all() and (three.mean <= three.high + 1e-12).all()


@pytest.mark.slow
def test_reproduce_smoke_writes_a_complete_report(tmp_path):
    """The whole pipeline at tiny budgets: every figure, table row and picture is there."""
    out = tmp_path / "r"
    assert main(["reproduce", "--profile", "smoke", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    for section in ("Fig. 8 and 9", "Fig. 10", "Fig. 11 and 12", "Table I", "Dynamic scenes",
                    "Aggregate over environment 1", "Every evaluation", "Which of the paper's claims held", "One episode per method"):  # fmt: skip
        assert f"## {section}" in report
    assert "missing" not in report
    # Beyond the paper: the shipped dynamic-scene models, evaluated beside the paper's methods.
    for scenario in ("env1-dynamic", "env2-dynamic"):
        assert re.search(rf"\| {scenario} \| PPO-SCA with tracks and lookahead \(shipped", report)
        assert (out / "evals" / scenario / "shipped-ppo-sca-lookahead-4.json").is_file()
    for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert (out / target).is_file(), target
    for row in ("| PPO-S | 94.0 |", "| DDPG | 80.0 |", "| A* | 66.0 |", "| RRT | 42.0 |"):
        assert row in report
    verdicts = ("**held**", "**did not hold**", "**inconclusive**")
    assert sum(report.count(v) for v in verdicts) >= 8
    # Run again: everything is reused, the report is rebuilt.
    assert main(["reproduce", "--profile", "smoke", "--out", str(out)]) == 0


def test_sigterm_stops_the_runner_like_ctrl_c():
    """`kill` (or a scheduler) must stop a reproduction as Ctrl-C does: jobs checkpoint."""
    import os
    import signal

    from deconav.evaluation.jobs import _sigterm_as_interrupt

    before = signal.getsignal(signal.SIGTERM)
    previous = _sigterm_as_interrupt()
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert signal.getsignal(signal.SIGTERM) == before


def test_report_costs_a_resumed_run_by_its_jobs_and_shows_relative_commands(tmp_path, monkeypatch):
    """A run resumed over several invocations: the last invocation ran one short job, but the
    run's cost is what all its jobs took (their job.json), shared among the workers."""
    from deconav.evaluation.paper_report import _shown, _timing

    for k, seconds in enumerate((3600.0, 1800.0, 1800.0)):
        d = tmp_path / "runs" / f"job{k}"
        d.mkdir(parents=True)
        (d / DONE_MARK).write_text(json.dumps({"wall_time_s": seconds}))
    (tmp_path / "wall_clock.json").write_text(
        json.dumps({"sessions": [{"profile": "full", "wall_time_s": 5.0, "workers": 2}]})
    )
    text = _timing(tmp_path)
    assert "the 3 jobs ran for 2.0 h together" in text
    assert "2 at a time: about 1.0 h of wall clock" in text
    monkeypatch.chdir(tmp_path)
    assert _shown(tmp_path / "runs" / "job0") == str(Path("runs") / "job0")
    assert _shown(Path("/elsewhere/run")) == "/elsewhere/run"
