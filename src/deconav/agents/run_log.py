"""Where a training run reports (``metrics.csv``, TensorBoard events, a progress bar, the rows
of episode and evaluation metrics) and how it stops cleanly on Ctrl-C or SIGTERM."""

from __future__ import annotations

import csv
import math
import signal
import sys
from pathlib import Path
from typing import Any

import numpy as np

from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT
from deconav.envs.episodes import EpisodeBatch, path_ratio

#: Columns of ``metrics.csv``, one row per PPO iteration (blank where nothing was measured).
METRIC_COLUMNS = (
    "iteration", "global_step", "wall_time", "steps_per_second", "rollout_seconds",
    "update_seconds", "lr",
    "loss", "policy_loss", "value_loss", "ca_value_loss", "aux_loss", "entropy", "approx_kl",
    "clip_fraction", "explained_variance", "epochs_done",
    "episodes", "episode_return", "episode_length", "success_rate", "collision_rate",
    "timeout_rate", "reward_base", "reward_progress", "reward_heading", "reward_clearance",
    "eval_success_rate", "eval_collision_rate", "eval_timeout_rate", "eval_return",
    "eval_path_length", "eval_path_ratio",
)  # fmt: skip


class RunLog:
    """Appends one row per iteration to ``metrics.csv`` (and TensorBoard if enabled).

    ``columns`` are the CSV's columns (PPO's :data:`METRIC_COLUMNS` unless a trainer, e.g. DDPG,
    logs others); ``iteration_column`` numbers the rows (DAgger's ``round``).

    On resume, rows after the checkpoint's iteration (written after the last checkpoint by a run
    that then crashed) are dropped, and so are TensorBoard's events after its step (rewritten
    without them: a purge marker leaves the duplicates to readers that honour it), so the files
    read as one uninterrupted run.
    """

    def __init__(
        self,
        out: Path,
        tensorboard: bool,
        resume_iteration: int | None,
        resume_step: int,
        columns: tuple[str, ...] = METRIC_COLUMNS,
        iteration_column: str = "iteration",
    ):
        self.path = out / "metrics.csv"
        self.columns = columns
        keep: list[dict[str, str]] = []
        if resume_iteration is not None and self.path.exists():
            with self.path.open(newline="") as f:
                keep = [
                    r for r in csv.DictReader(f) if int(r[iteration_column]) <= resume_iteration
                ]
        self._file = self.path.open("w", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=columns, extrasaction="ignore")
        self._csv.writeheader()
        self._csv.writerows(keep)
        self._file.flush()
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            if resume_iteration is not None:
                _drop_events_after(out / "tb", resume_step)
            self._tb = SummaryWriter(str(out / "tb"))

    def write(self, row: dict[str, Any]) -> None:
        self._csv.writerow({k: _fmt(row.get(k)) for k in self.columns})
        self._file.flush()
        if self._tb is not None:
            step = int(row["global_step"])
            for k, v in row.items():
                if k not in ("iteration", "global_step") and _is_number(v):
                    group = "eval" if k.startswith("eval_") else "train"
                    self._tb.add_scalar(f"{group}/{k}", float(v), step)

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()


def _drop_events_after(tb: Path, step: int) -> None:
    """Rewrite the event files in ``tb`` without the events of steps after ``step``."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    for path in sorted(tb.glob("events.out.tfevents.*")):
        events = list(EventFileLoader(str(path)).Load())
        keep = [e for e in events if e.step <= step or not e.HasField("summary")]
        if len(keep) == len(events):
            continue
        writer = EventFileWriter(str(tb), filename_suffix=".resumed")
        for event in keep:
            if not event.HasField("file_version"):  # the writer starts with its own
                writer.add_event(event)
        writer.close()
        path.unlink()


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v))


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


class Progress:
    """A rich progress bar on a terminal; plain lines otherwise (logs, CI)."""

    def __init__(self, total: int, done: int, title: str, enabled: bool = True):
        self.enabled = enabled
        self.live = enabled and sys.stderr.isatty()
        self.total = total
        self._bar = None
        if self.live:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[status]}"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                transient=False,
            )
            self._task = self._bar.add_task(title, total=total, completed=done, status="")
            self._bar.start()

    def update(self, done: int, status: str) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=done, status=status)

    def message(self, text: str) -> None:
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.console.print(text)
        else:
            print(text, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


def crossed(before: int, now: int, every: int) -> bool:
    """Whether a multiple of ``every`` lies in (before, now] (stateless, so resume agrees)."""
    return every > 0 and now // every > before // every


def episode_row(returns: list, lengths: list, outcomes: list) -> dict[str, float]:
    if not returns:
        return {"episodes": 0}
    o = np.asarray(outcomes)
    return {
        "episodes": len(returns),
        "episode_return": float(np.mean(returns)),
        "episode_length": float(np.mean(lengths)),
        "success_rate": float(np.mean(o == SUCCESS)),
        "collision_rate": float(np.mean(o == COLLISION)),
        "timeout_rate": float(np.mean(o == TIMEOUT)),
    }


def eval_row(ev: EpisodeBatch, optimal: np.ndarray) -> dict[str, float]:
    """Evaluation metrics; ``optimal`` is L* per episode, for the path-difference ratio."""
    ok = ev.outcome == SUCCESS
    ratio = path_ratio(ev, optimal)
    return {
        "eval_success_rate": ev.rate(SUCCESS),
        "eval_collision_rate": ev.rate(COLLISION),
        "eval_timeout_rate": ev.rate(TIMEOUT),
        "eval_return": float(ev.episode_return.mean()),
        "eval_path_length": float(ev.path_length[ok].mean()) if ok.any() else float("nan"),
        "eval_path_ratio": float(ratio.mean()) if len(ratio) else float("nan"),
    }


def status_text(row: dict[str, Any], recent) -> str:
    text = f"{row['steps_per_second']:,.0f} steps/s"
    if recent:
        r = np.array(recent)
        text += f"  return {r[:, 0].mean():7.1f}  success {np.mean(r[:, 1] == SUCCESS):4.0%}"
    return text


class StopSignal:
    """Turns the first Ctrl-C (SIGINT) or SIGTERM, what job schedulers and ``kill`` send, into a
    flag the loop checks between iterations (the run then checkpoints and stops cleanly); a
    second one interrupts at once."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.flag = False
        self._previous: dict = {}

    def _handler(self, signum, frame):
        if self.flag:
            raise KeyboardInterrupt
        self.flag = True

    def __enter__(self):
        try:
            self._previous = {s: signal.signal(s, self._handler) for s in self.SIGNALS}
        except ValueError:  # not in the main thread: leave the signals alone
            self._previous = {}
        return self

    def __exit__(self, *exc):
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        self._previous = {}
        return False
