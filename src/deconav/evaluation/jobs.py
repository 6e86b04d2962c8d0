"""A job list of ``deconav`` commands, and the backends that run it.

Each :class:`Job` is a plain command line (``deconav train ...``, ``deconav eval ... --json``)
plus the file that shows it is done, so the same list can go to any backend unchanged:
:func:`as_shell` prints it as a script, :class:`LocalBackend` (the default) runs it in processes
on this machine, and ``deconav.evaluation.ray_jobs.RayBackend`` runs it as Ray tasks on a
cluster (``backends.make_backend("ray")``; Ray is an optional extra and only that backend imports it).

Whatever the backend, :func:`run_jobs` skips jobs whose output exists, starts a job only once the
jobs whose outputs it reads have finished (:func:`waits_for`), resumes interrupted training runs,
writes each finished job's ``job.json`` and, on Ctrl-C or SIGTERM, lets the running jobs
checkpoint before it exits.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

from deconav.errors import DecoNavError

DONE_MARK = "job.json"
"""Written beside a job's output when it has finished: its command, exit status and wall clock."""

BACKENDS = ("local", "ray")

THREAD_VARIABLES = (
    "NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
)  # fmt: skip
"""The environment variables that size numba's, torch's (OpenMP) and the BLAS thread pools."""


@dataclass(frozen=True)
class Job:
    """One command of the list.

    Args:
        name: unique, readable id (``train/env1-static/ppo-s/s0``).
        argv: the ``deconav`` arguments.
        workdir: where the job's outputs go; ``workdir/job.json`` marks it done.
        stdout_to: file that receives the command's standard output (e.g. ``--json`` results).
        resume_argv: the arguments that continue the job when ``workdir`` holds a checkpoint.
        cost: rough relative run time, so the longest jobs start first.
        cpus: cores the job uses; a backend reserves them and sizes the thread pools to match.
    """

    name: str
    argv: tuple[str, ...]
    workdir: str
    stdout_to: str | None = None
    resume_argv: tuple[str, ...] | None = None
    cost: float = 1.0
    cpus: int = 1

    @property
    def done(self) -> bool:
        return (Path(self.workdir) / DONE_MARK).is_file() and (
            self.stdout_to is None or Path(self.stdout_to).is_file()
        )

    def command(self) -> list[str]:
        """The command to run now: the resume command if a checkpoint is waiting."""
        resumable = self.resume_argv and (Path(self.workdir) / "checkpoint.pt").is_file()
        argv = self.resume_argv if resumable else self.argv
        return [sys.executable, "-m", "deconav.cli", *argv]


class Backend(Protocol):
    """Runs jobs. ``run`` starts each job of ``todo`` once the jobs named in its ``waits_for``
    entry have finished, calls ``finished(job, wall_seconds, **record)`` as each one ends well
    (``record``: what the ``job.json`` mark should add, e.g. the node that ran it), raises a
    DecoNavError naming the first that fails, and on KeyboardInterrupt stops the running jobs
    (training checkpoints) before re-raising it."""

    slots: int
    """How many jobs run at once (for the report's cost)."""

    def run(
        self,
        todo: list[Job],
        waits_for: dict[str, set[str]],
        finished: Callable[[Job, float], None],
    ) -> None: ...

    def close(self) -> None:
        """Release what the backend holds (a cluster connection)."""


def as_shell(jobs: Sequence[Job]) -> str:
    """The job list as a shell script (one command per line), for other backends."""
    lines = ["#!/usr/bin/env bash", "set -euo pipefail"]
    for job in jobs:
        cmd = "deconav " + shlex.join(job.argv)
        if job.stdout_to:
            cmd += f" > {shlex.quote(job.stdout_to)}"
        lines.append(cmd)
    return "\n".join(lines) + "\n"


def train_job(
    name: str,
    scenario: str,
    algo: str,
    steps: int | None,
    seed: int,
    out: str | Path,
    sets: Sequence[str] = (),
) -> Job:
    """A ``deconav train`` job writing run directory ``out`` (resumable from its checkpoint).

    Args:
        name: the job's id.
        scenario: built-in name or scenario YAML.
        algo: ``--algo`` (the PPO family or ``ddpg``).
        steps: ``--steps`` (None: the config's).
        seed: ``--seed``.
        out: the run directory.
        sets: ``--set KEY=VALUE`` fields, in order.
    """
    argv = ["train", scenario, "--algo", algo]
    argv += ["--steps", str(steps)] if steps is not None else []
    argv += ["--seed", str(seed), "--out", str(out), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    cost = (steps or 1_000_000) * (20 if algo == "ddpg" else 1)
    return Job(name, tuple(argv), str(out), resume_argv=("train", "--resume", str(out), "--quiet"),
               cost=cost)  # fmt: skip


def eval_job(
    name: str, scenario: str, controller: str, episodes: int, result: str | Path, seed: int = 0
) -> Job:
    """A ``deconav eval ... --json`` job whose JSON summary goes to ``result``.

    Args:
        name: the job's id.
        scenario: built-in name or scenario YAML.
        controller: a run directory, model file or planner name.
        episodes: ``--episodes``.
        result: the ``.json`` file; its log and mark go in the directory of the same stem.
        seed: suite seed (0: the held-out suite).
    """
    result = Path(result)
    argv = (
        "eval",
        scenario,
        controller,
        "--episodes",
        str(episodes),
        "--seed",
        str(seed),
        "--json",
    )
    return Job(name, argv, str(result.with_suffix("")), stdout_to=str(result), cost=episodes * 100)


def threaded_env(cpus: int = 1, base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with every thread pool sized to ``cpus``:
    small networks and the simulator are fastest single-threaded, and jobs sharing a machine
    must not spin more threads than the cores they reserved."""
    env = dict(os.environ if base is None else base)
    for var in THREAD_VARIABLES:
        env[var] = str(cpus)
    env.setdefault("MPLBACKEND", "Agg")
    return env


def waits_for(jobs: Sequence[Job]) -> dict[str, set[str]]:
    """For each job, the other jobs whose output directory one of its arguments names (an
    evaluation reads its training run): it must not start before they finish."""
    owners = {str(Path(j.workdir).resolve()): j.name for j in jobs}
    deps: dict[str, set[str]] = {}
    for job in jobs:
        names = set()
        for arg in job.argv:
            if "/" in arg or arg in owners:
                owner = owners.get(str(Path(arg).resolve()))
                if owner is not None and owner != job.name:
                    names.add(owner)
        deps[job.name] = names
    return deps


def run_jobs(
    jobs: Sequence[Job],
    workers: int = 2,
    echo: Callable[[str], None] = print,
    backend: Backend | None = None,
) -> dict[str, float]:
    """Run the jobs that are not done, on ``backend`` (default: ``workers`` local processes).
    Returns the wall clock of each job run.

    A failing job stops the run with a DecoNavError naming it and its log; finished jobs stay
    finished, so running again continues where it stopped.
    """
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise DecoNavError("job list: job names must be unique")
    backend = backend or LocalBackend(workers)
    todo = sorted((j for j in jobs if not j.done), key=lambda j: -j.cost)
    skipped = len(jobs) - len(todo)
    if skipped:
        echo(f"{skipped} of {len(jobs)} jobs already done, reused")
    pending = {j.name for j in todo}
    deps = {name: d & pending for name, d in waits_for(jobs).items() if name in pending}
    times: dict[str, float] = {}

    def finished(job: Job, wall: float, **record) -> None:
        times[job.name] = wall
        mark = {"argv": list(job.argv), "wall_time_s": wall, **_jsonable(job), **record}
        (Path(job.workdir) / DONE_MARK).write_text(json.dumps(mark, indent=1))
        echo(f"[{len(times)}/{len(todo)}] {job.name} ({wall:.0f} s)")

    previous_term = _sigterm_as_interrupt()
    try:
        backend.run(todo, deps, finished)
    finally:
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)
    return times


def ready(todo: list[Job], waits_for: dict[str, set[str]], done: set[str]) -> list[Job]:
    """The jobs of ``todo`` (in order) whose inputs are all among ``done``."""
    return [j for j in todo if waits_for.get(j.name, set()) <= done]


def failure(job: Job, rc: int) -> DecoNavError:
    """The error of a job that exited with ``rc`` (its half-written result removed)."""
    if job.stdout_to:
        Path(job.stdout_to).unlink(missing_ok=True)
    return DecoNavError(f"{job.name}: failed (exit {rc}); see {Path(job.workdir) / 'job.log'}")


class LocalBackend:
    """Up to ``workers`` jobs at a time, each a process on this machine (one thread each)."""

    def __init__(self, workers: int = 2):
        self.slots = max(1, workers)

    def close(self) -> None:
        pass

    def run(self, todo, waits_for, finished) -> None:
        todo = list(todo)
        running: dict[str, tuple[Job, subprocess.Popen, float, object, object]] = {}
        done: set[str] = set()
        try:
            while todo or running:
                for job in ready(todo, waits_for, done)[: self.slots - len(running)]:
                    todo.remove(job)
                    running[job.name] = (job, *self._start(job))
                if not running:
                    raise DecoNavError(f"job list: {todo[0].name} waits for a job not in the list")
                time.sleep(0.05)
                for name in list(running):
                    job, proc, t0, log, out = running[name]
                    rc = proc.poll()
                    if rc is None:
                        continue
                    del running[name]
                    for f in {id(log): log, id(out): out}.values():
                        f.close()
                    if rc != 0:
                        raise failure(job, rc)
                    done.add(name)
                    finished(job, time.perf_counter() - t0)
        except KeyboardInterrupt:
            # The children got the same Ctrl-C only if they share our terminal's process group;
            # they run in their own sessions, so pass it on: training checkpoints and exits.
            for _, proc, *_ in running.values():
                proc.send_signal(signal.SIGINT)
            for _, proc, *_ in running.values():
                proc.wait()
            raise

    @staticmethod
    def _start(job: Job):
        Path(job.workdir).mkdir(parents=True, exist_ok=True)
        log = open(Path(job.workdir) / "job.log", "w")  # noqa: SIM115 (closed on exit)
        out = open(job.stdout_to, "w") if job.stdout_to else log  # noqa: SIM115
        proc = subprocess.Popen(
            job.command(), stdout=out, stderr=log, env=threaded_env(job.cpus),
            start_new_session=True,
        )  # fmt: skip
        return proc, time.perf_counter(), log, out


def _sigterm_as_interrupt():
    """Treat SIGTERM (``kill``, schedulers; a background job may have Ctrl-C ignored) as Ctrl-C:
    the running jobs checkpoint and stop. Returns the previous handler (None off the main
    thread)."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:
        return None


def _jsonable(job: Job) -> dict:
    d = asdict(job)
    d.pop("argv")
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
