"""A job list of ``deconav`` commands, run in parallel processes on this machine.

Each :class:`Job` is a plain command line (``deconav train ...``, ``deconav eval ... --json``)
plus the file that shows it is done, so the same list can go to another backend (a shell script,
a cluster queue) unchanged: :func:`as_shell` prints it. The local runner starts up to ``workers``
processes (one thread each: small networks and the simulator are fastest single-threaded), skips
jobs whose output exists, resumes interrupted training runs, and on Ctrl-C lets the running jobs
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

from deconav.errors import DecoNavError

DONE_MARK = "job.json"
"""Written beside a job's output when it has finished: its command, exit status and wall clock."""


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
    """

    name: str
    argv: tuple[str, ...]
    workdir: str
    stdout_to: str | None = None
    resume_argv: tuple[str, ...] | None = None
    cost: float = 1.0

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


def as_shell(jobs: Sequence[Job]) -> str:
    """The job list as a shell script (one command per line), for other backends."""
    lines = ["#!/usr/bin/env bash", "set -euo pipefail"]
    for job in jobs:
        cmd = "deconav " + shlex.join(job.argv)
        if job.stdout_to:
            cmd += f" > {shlex.quote(job.stdout_to)}"
        lines.append(cmd)
    return "\n".join(lines) + "\n"


def _single_threaded_env() -> dict[str, str]:
    env = dict(os.environ)
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"
    env.setdefault("MPLBACKEND", "Agg")
    return env


def run_jobs(
    jobs: Sequence[Job], workers: int = 2, echo: Callable[[str], None] = print
) -> dict[str, float]:
    """Run the jobs that are not done, ``workers`` at a time. Returns wall clock per job run.

    A failing job stops the run with a DecoNavError naming it and its log; finished jobs stay
    finished, so running again continues where it stopped.
    """
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise DecoNavError("job list: job names must be unique")
    todo = sorted((j for j in jobs if not j.done), key=lambda j: -j.cost)
    skipped = len(jobs) - len(todo)
    if skipped:
        echo(f"{skipped} of {len(jobs)} jobs already done, reused")
    running: dict[str, tuple[Job, subprocess.Popen, float, object, object]] = {}
    times: dict[str, float] = {}
    env = _single_threaded_env()
    total, finished = len(todo), 0
    previous_term = _sigterm_as_interrupt()
    try:
        while todo or running:
            while todo and len(running) < max(1, workers):
                job = todo.pop(0)
                Path(job.workdir).mkdir(parents=True, exist_ok=True)
                log = open(Path(job.workdir) / "job.log", "w")  # noqa: SIM115 (closed on exit)
                out = open(job.stdout_to, "w") if job.stdout_to else log  # noqa: SIM115
                proc = subprocess.Popen(
                    job.command(), stdout=out, stderr=log, env=env, start_new_session=True
                )
                running[job.name] = (job, proc, time.perf_counter(), log, out)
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
                    if job.stdout_to:
                        Path(job.stdout_to).unlink(missing_ok=True)
                    raise DecoNavError(
                        f"{job.name}: failed (exit {rc}); see {Path(job.workdir) / 'job.log'}"
                    )
                wall = time.perf_counter() - t0
                times[name] = wall
                mark = {"argv": list(job.argv), "wall_time_s": wall, **_jsonable(job)}
                (Path(job.workdir) / DONE_MARK).write_text(json.dumps(mark, indent=1))
                finished += 1
                echo(f"[{finished}/{total}] {name} ({wall:.0f} s)")
    except KeyboardInterrupt:
        # The children got the same Ctrl-C only if they share our terminal's process group;
        # they run in their own sessions, so pass it on: training checkpoints and exits.
        for _, proc, *_ in running.values():
            proc.send_signal(signal.SIGINT)
        for _, proc, *_ in running.values():
            proc.wait()
        raise
    finally:
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)
    return times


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
