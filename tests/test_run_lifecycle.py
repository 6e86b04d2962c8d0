"""The run lifecycle under faults: kill -9, a full disk, replayed steps, bad starts and resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch

from deconav.agents.config import train_config
from deconav.agents.ppo import train
from deconav.cli import main as cli_main
from test_agents_train import TINY as TRAIN_TINY

# test_agents_train's tiny PPO, with a smaller evaluation only at the end.
TINY = {**TRAIN_TINY, "eval_episodes": 4, "eval_every": 0}
TIMING = {"wall_time", "steps_per_second", "rollout_seconds", "update_seconds"}


def tiny(steps: int, **changes):
    return train_config("ppo-s", overrides={**TINY, "total_steps": steps, **changes})


def sets(values: dict) -> list[str]:
    return [x for k, v in values.items() for x in ("--set", f"{k}={v}".replace("'", ""))]


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["model"]


def learning_rows(out: Path) -> list[list[str]]:
    lines = (out / "metrics.csv").read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, name in enumerate(header) if name not in TIMING]
    return [[row.split(",")[i] for i in keep] for row in lines]


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_kill_9_after_a_timed_checkpoint_resumes_bitwise(tmp_path, start_cli):
    """The first checkpoint comes from the wall clock alone (``checkpoint_every`` is far away);
    a SIGKILL right after it, then ``--resume``: the same model and metrics, bit for bit."""
    steps = 120 * 256
    values = {**TINY, "checkpoint_every": 10**9, "checkpoint_seconds": 0.5}
    straight = tmp_path / "straight"
    train("env1-static", tiny(steps, **values), straight, progress=False)

    out = tmp_path / "killed"
    argv = ["train", "env1-static", "--steps", str(steps), "--out", str(out), "--quiet"]
    proc = start_cli([*argv, *sets(values)])
    deadline = time.time() + 600  # a loaded machine starts slowly
    while not (out / "checkpoint.pt").exists() and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "model.pt").exists(), "the run ended before the kill: make it longer"
    saved = torch.load(out / "checkpoint.pt", weights_only=True)
    assert 0 < saved["global_step"] < steps

    done = start_cli(["train", "--resume", str(out), "--quiet"])
    stdout, stderr = done.communicate(timeout=600)
    assert done.returncode == 0, stderr
    a, b = weights(straight / "model.pt"), weights(out / "model.pt")
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert learning_rows(straight) == learning_rows(out)


def test_checkpoints_by_wall_clock_between_step_checkpoints(tmp_path, monkeypatch):
    """With ``checkpoint_seconds`` 0 every iteration checkpoints; with an hour, only the end."""
    import deconav.agents.run as run_module

    saved_steps = []
    real = run_module.Run.save_checkpoint

    def recording(self, payload):
        saved_steps.append(payload["global_step"])
        real(self, payload)

    monkeypatch.setattr(run_module.Run, "save_checkpoint", recording)
    cfg = tiny(4 * 256, checkpoint_every=10**9, checkpoint_seconds=0.0)
    train("env1-static", cfg, tmp_path / "a", progress=False)
    assert saved_steps == [256, 512, 768, 1024]
    saved_steps.clear()
    cfg = tiny(4 * 256, checkpoint_every=10**9, checkpoint_seconds=3600.0)
    train("env1-static", cfg, tmp_path / "b", progress=False)
    assert saved_steps == [1024]


def _scalar_points(tb: Path) -> list[tuple[str, int]]:
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    points = []
    for f in sorted(tb.glob("events.out.tfevents.*")):
        for event in EventFileLoader(str(f)).Load():
            points += [(v.tag, event.step) for v in event.summary.value]
    return points


def test_tensorboard_has_no_duplicate_points_after_a_resume(tmp_path):
    """A run that got past its last checkpoint before it died replays those steps on resume:
    TensorBoard must hold each (tag, step) once, the same points as an uninterrupted run."""
    cfg = tiny(6 * 256, tensorboard=True)
    straight, out = tmp_path / "straight", tmp_path / "run"
    train("env1-static", cfg, straight, progress=False)
    train("env1-static", cfg, out, progress=False, max_iterations=2)
    last_good = (out / "checkpoint.pt").read_bytes()
    train("env1-static", None, out, resume=True, progress=False, max_iterations=2)
    (out / "checkpoint.pt").write_bytes(last_good)  # died after step 4, checkpoint of step 2
    train("env1-static", None, out, resume=True, progress=False)
    points = _scalar_points(out / "tb")
    assert len(points) == len(set(points))
    assert sorted(points) == sorted(_scalar_points(straight / "tb"))
    assert learning_rows(straight) == learning_rows(out)


_FULL_DISK = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from deconav.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_full_disk_during_a_checkpoint_is_one_line_and_keeps_the_last_good_one(tmp_path):
    out = tmp_path / "run"
    train("env1-static", tiny(4 * 256, checkpoint_every=256), out, progress=False,
          max_iterations=2)  # fmt: skip
    good = (out / "checkpoint.pt").read_bytes()
    script = tmp_path / "full_disk.py"
    script.write_text(textwrap.dedent(_FULL_DISK.format(limit=len(good) // 2)))
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run(
        [sys.executable, str(script), "train", "--resume", str(out), "--quiet"],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "checkpoint.pt" in err[0] and "cannot write" in err[0], err
    assert (out / "checkpoint.pt").read_bytes() == good
    assert not list(out.glob(".checkpoint.pt.*"))


def test_stale_temporary_files_of_a_kill_are_removed_on_start_and_resume(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / ".checkpoint.pt.abc123").write_bytes(b"")
    (out / ".model.pt.x9").write_bytes(b"")
    (out / "notes.txt").write_text("mine")
    train("env1-static", tiny(256), out, progress=False, max_iterations=1)
    assert not list(out.glob(".*.pt.*"))
    (out / ".checkpoint.pt.k7").write_bytes(b"")
    train("env1-static", None, out, resume=True, progress=False)
    assert not list(out.glob(".*.pt.*"))
    assert (out / "notes.txt").read_text() == "mine"  # only the temporaries go


def test_resume_with_steps_below_the_progress_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    train("env1-static", tiny(4 * 256), out, progress=False, max_iterations=3)
    config = (out / "config.yaml").read_text()
    assert cli_main(["train", "--resume", str(out), "--steps", "256", "--quiet"]) == 2
    line = one_error_line(capsys)
    assert "--steps" in line and "768" in line and str(out) in line
    assert (out / "config.yaml").read_text() == config


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--seed", "-1"], "seed"),
        (["--set", "action_type=continuous", "--set", "action_lookahead=3"], "action_lookahead"),
        (["--algo", "ddpg", "--set", "action_lookahead=3"], "action_lookahead"),
        (["--set", "beams=0"], "beams"),
        (["--set", "init_model=/nonexistent/model.pt"], "/nonexistent"),  # found in the setup
    ],
)
def test_a_failed_start_leaves_no_run_directory(tmp_path, capsys, argv, needle):
    out = tmp_path / "run"
    assert cli_main(["train", "env1-static", *argv, "--out", str(out), "--quiet"]) == 2
    assert needle in one_error_line(capsys)
    assert not out.exists()


def test_config_given_a_directory_is_one_line_naming_it(tmp_path, capsys):
    argv = ["train", "env1-static", "--config", str(tmp_path), "--out", str(tmp_path / "r")]
    assert cli_main(argv) == 2
    assert str(tmp_path) in one_error_line(capsys)


@pytest.mark.parametrize("command", ["train", "imitate"])
@pytest.mark.parametrize("text", ["- a\n- b\n", "just text\n", ": : :\n"])
def test_a_run_config_that_is_no_mapping_is_one_line_naming_it(tmp_path, capsys, command, text):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.yaml").write_text(text)
    assert cli_main([command, "--resume", str(out)]) == 2
    assert str(out / "config.yaml") in one_error_line(capsys)
