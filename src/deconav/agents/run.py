"""The life of a training run, the same for PPO, DDPG and DAgger.

A trainer makes a :class:`Run` (which resolves the config, and on resume the checkpoint it
continues from) and, inside ``with run:`` (the process's thread settings, restored on exit),
builds its environments and networks, then calls :meth:`Run.begin`: that writes
``config.yaml`` (only once the setup has succeeded, so a failed start leaves no stub
directory), opens ``metrics.csv`` / TensorBoard and the progress bar and turns Ctrl-C / SIGTERM
into :attr:`Run.stopping`. While training the trainer asks :meth:`Run.checkpoint_due` (every ``checkpoint_every``
steps *or* ``checkpoint_seconds`` of wall clock, so a kill -9 loses minutes, not the run), saves
through :meth:`Run.save_checkpoint` (atomic: a failed write is one :class:`DecoNavError` line
and the last good checkpoint stays), and records evaluations with :meth:`Run.evaluation_row`
and :meth:`Run.keep_best` (``best.pt``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from deconav.agents import checkpoint as ckpt
from deconav.agents.cpu import configure_small_networks
from deconav.agents.run_log import METRIC_COLUMNS, Progress, RunLog, StopSignal, crossed, eval_row
from deconav.agents.settings import read_yaml
from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT
from deconav.envs.episodes import EpisodeBatch, optimal_lengths
from deconav.envs.scenario import Scenario, load_scenario
from deconav.envs.sites import check_training_seeds
from deconav.errors import DecoNavError
from deconav.sim import set_sim_threads

#: Files of a run directory that are written atomically (through ``.NAME.*`` temporary files).
ATOMIC_FILES = ("checkpoint.pt", "model.pt", "best.pt")


@dataclass
class TrainResult:
    """What a trainer's ``train`` leaves behind."""

    out: Path
    global_step: int
    interrupted: bool
    final_eval: EpisodeBatch | None
    wall_time: float


def scenario_label(scenario: str | Scenario) -> str:
    """The scenario as recorded in a run's files (its name or YAML path)."""
    return scenario if isinstance(scenario, str) else (scenario.source or scenario.name)


def training_seeds(seed: int, num_envs: int) -> list[int]:
    """One stream seed per training env, disjoint from small evaluation seeds in practice."""
    return [int(s) for s in np.random.SeedSequence([seed, 7]).generate_state(num_envs, np.uint64)]


def run_record(run_dir: str | Path) -> dict[str, Any]:
    """The ``config.yaml`` of a run directory (one clear line if it is missing or no mapping)."""
    return read_yaml(Path(run_dir) / "config.yaml")


def run_algo(run_dir: str | Path) -> str | None:
    """The algorithm of a run directory (``algo`` in its ``config.yaml``)."""
    return run_record(run_dir).get("algo")


def run_scenario(run_dir: str | Path) -> str:
    """The scenario a run directory was trained on, from its ``config.yaml``."""
    path = Path(run_dir) / "config.yaml"
    scenario = run_record(run_dir).get("scenario")
    if not isinstance(scenario, str):
        raise DecoNavError(f"{path}: field 'scenario' missing; give the SCENARIO as well")
    return scenario


def remove_stale_temporaries(out: Path) -> None:
    """Delete the temporary files a kill during an atomic write leaves (``.checkpoint.pt.*``)."""
    for name in ATOMIC_FILES:
        for tmp in out.glob(f".{name}.*"):
            tmp.unlink(missing_ok=True)


class Run:
    """One run directory: its config, the checkpoint it resumes from, and its bookkeeping.

    Args:
        scenario: scenario name or YAML path (or a Scenario).
        cfg: the trainer's config; ignored on resume (the checkpoint's is used).
        out: the run directory.
        resume: continue from ``out/checkpoint.pt``.
        checkpoint_format: the trainer's checkpoint format tag.
        load_config: ``(values, source) -> config`` of the trainer (checks saved values).
        default_config: the trainer's config when ``cfg`` is None.
        total_steps: override the config's ``total_steps`` (refused below a resumed run's
            progress rather than silently rewriting the run's config).
        sim_threads: set the simulator's threads to the config's ``sim_threads`` while the
            run is open (``with run:``).
    """

    def __init__(
        self,
        scenario: str | Scenario,
        cfg: Any,
        out: str | Path,
        *,
        resume: bool,
        checkpoint_format: str,
        load_config: Callable[[Any, Path], Any],
        default_config: Callable[[], Any],
        total_steps: int | None = None,
        sim_threads: bool = True,
    ):
        configure_small_networks()
        self.out = Path(out)
        self.label = scenario_label(scenario)
        self.format = checkpoint_format
        self.state: dict[str, Any] | None = None
        if resume:
            self.state = ckpt.load_resume(self.out, checkpoint_format, self.label)
            cfg = load_config(self.state["config"], self.out / "checkpoint.pt")
        cfg = cfg if cfg is not None else default_config()
        if total_steps is not None:
            done = int(self.state.get("global_step", 0)) if self.state is not None else 0
            if total_steps < done:
                raise DecoNavError(
                    f"{self.out}: --steps: {total_steps:,} is below the run's progress "
                    f"({done:,} steps done); give at least {done:,}"
                )
            cfg = dataclasses.replace(cfg, total_steps=int(total_steps))
        self.cfg = cfg
        self._sim_threads = cfg.sim_threads if sim_threads else None
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        saved = self.state or {}
        self.wall_offset = float(saved.get("wall_time", 0.0))
        self.best_eval = float(saved.get("best_eval", -1.0))
        self.eval_seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
        if self.scenario.site is not None:  # floors from HELD_OUT_SEED up are for testing only
            check_training_seeds(cfg.eval_seed, cfg.eval_episodes, "eval_seed")
        self._eval_optimal: np.ndarray | None = None  # L* of the (always the same) eval episodes
        self._stop = StopSignal()
        self.log: RunLog | None = None
        self.progress: Progress | None = None
        self._start = time.perf_counter()
        self._last_checkpoint = self._start

    # -- the session ---------------------------------------------------------------------------

    def __enter__(self) -> Run:
        """Set the simulator's threads (before the trainer builds its environments, which size
        their stepping by it); everything the run sets or opens is undone on exit."""
        self._stack = contextlib.ExitStack()
        if self._sim_threads is not None:
            before = set_sim_threads(self._sim_threads)
            self._stack.callback(set_sim_threads, before)
        return self

    def __exit__(self, *exc) -> bool:
        self._stack.close()
        return False

    def begin(
        self,
        record: dict[str, Any],
        *,
        iteration: int,
        global_step: int,
        columns: tuple[str, ...] = METRIC_COLUMNS,
        title: str | None = None,
        progress: bool = True,
        tensorboard: bool = False,
        flush_denormal: bool = True,
        iteration_column: str = "iteration",
    ) -> None:
        """Start training, once the setup has succeeded: write ``config.yaml`` (``record``),
        open ``metrics.csv`` / TensorBoard and the progress bar, catch the stop signals.

        ``iteration`` / ``global_step`` are where the run stands (rows of ``metrics.csv`` after
        ``iteration`` are dropped on resume); ``title`` None shows no progress bar;
        ``flush_denormal`` sets torch's flag (Adam's second moments decay into denormals, which
        are 10x slower; the flag is process-wide, hence restored on exit).
        """
        self.out.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(self.out)
        (self.out / "config.yaml").write_text(yaml.safe_dump(record, sort_keys=False))
        resumed = iteration if self.state is not None else None
        if flush_denormal:
            torch.set_flush_denormal(True)
            self._stack.callback(torch.set_flush_denormal, False)
        self.log = RunLog(self.out, tensorboard, resumed, global_step, columns, iteration_column)
        self._stack.callback(self.log.close)
        if title is not None:
            self.progress = Progress(self.cfg.total_steps, global_step, title, progress)
            self._stack.callback(self.progress.close)
        self._stack.enter_context(self._stop)
        self._start = self._last_checkpoint = time.perf_counter()

    @property
    def stopping(self) -> bool:
        """Whether Ctrl-C or SIGTERM asked the run to checkpoint and stop."""
        return self._stop.flag

    def elapsed(self) -> float:
        """Seconds of this session so far."""
        return time.perf_counter() - self._start

    def wall_time(self) -> float:
        """Seconds of training over all sessions of the run."""
        return self.wall_offset + self.elapsed()

    # -- checkpoints ---------------------------------------------------------------------------

    def checkpoint_due(self, before: int, now: int) -> bool:
        """Whether ``checkpoint_every`` steps were crossed in (before, now] or the last
        checkpoint is ``checkpoint_seconds`` old."""
        cfg = self.cfg
        late = time.perf_counter() - self._last_checkpoint >= cfg.checkpoint_seconds
        return crossed(before, now, cfg.checkpoint_every) or late

    def save_checkpoint(self, payload: dict[str, Any]) -> None:
        """Write ``checkpoint.pt`` atomically: the trainer's ``payload`` plus the run's own
        fields (format, scenario, wall time, best evaluation)."""
        state = {
            "format": self.format,
            "scenario": self.label,
            "wall_time": self.wall_time(),
            "best_eval": self.best_eval,
            **payload,
        }
        ckpt.save_atomic(state, self.out / "checkpoint.pt")
        self._last_checkpoint = time.perf_counter()

    # -- evaluation ----------------------------------------------------------------------------

    def evaluation_row(self, ev: EpisodeBatch, step: int) -> dict[str, float]:
        """The ``eval_*`` metrics of an evaluation at ``step``, announced on the progress bar."""
        if self._eval_optimal is None:
            self._eval_optimal = optimal_lengths(self.scenario, ev)
        if self.progress is not None:
            self.progress.message(
                f"step {step:,}: eval success {ev.rate(SUCCESS):.0%} "
                f"collision {ev.rate(COLLISION):.0%} timeout {ev.rate(TIMEOUT):.0%} "
                f"({len(self.eval_seeds)} episodes)"
            )
        return eval_row(ev, self._eval_optimal)

    def keep_best(self, ev: EpisodeBatch, save: Callable[[Path, dict[str, Any]], None], **extra):
        """If ``ev`` beats the best success so far, ``save(out/best.pt, extra)`` the policy."""
        if ev.rate(SUCCESS) > self.best_eval:
            self.best_eval = ev.rate(SUCCESS)
            save(self.out / "best.pt", {**extra, "eval_success": self.best_eval})
