"""DDPG (Stable-Baselines3) as a baseline: the run's outputs, resume, Ctrl-C, the Controller."""

from __future__ import annotations

import csv
import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from deconav.agents.ddpg import CHECKPOINT_FORMAT, DDPG_COLUMNS, MODEL_FORMAT, train
from deconav.agents.ddpg_config import ddpg_config
from deconav.agents.policy import DDPGController, PolicyController, load_policy
from deconav.cli import main as cli_main
from deconav.envs import DecoNavEnv
from deconav.evaluation.evaluate import evaluate

# A tiny budget: 3000 steps, 625 gradient steps, a few seconds.
TINY = {
    "num_envs": 4,
    "learning_starts": 500,
    "batch_size": 64,
    "buffer_size": 10_000,
    "gradient_steps": 1,
    "hidden_sizes": [32, 32],
    "log_every": 1000,
    "eval_every": 1000,
    "eval_episodes": 8,
    "checkpoint_every": 1000,
}
TIMING = {"wall_time", "steps_per_second"}


def sets(values: dict) -> list[str]:
    return [x for k, v in values.items() for x in ("--set", f"{k}={v}")]


def read_metrics(out: Path) -> list[dict[str, str]]:
    with (out / "metrics.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ddpg") / "run"
    argv = ["train", "env1-static", "--algo", "ddpg", "--steps", "3000", "--seed", "1"]
    assert cli_main([*argv, "--out", str(out), "--quiet", *sets(TINY)]) == 0
    return out


def test_cli_run_writes_the_same_outputs_as_ppo(tiny_run, tensorboard_scalars):
    out = tiny_run
    for name in ("config.yaml", "metrics.csv", "model.pt", "best.pt", "checkpoint.pt"):
        assert (out / name).is_file(), name
    scalars = tensorboard_scalars(out / "tb")  # read back: an empty events file fails here
    logged = [int(r["global_step"]) for r in read_metrics(out)]
    assert [step for step, _ in scalars["train/wall_time"]] == logged
    saved_cfg = (out / "config.yaml").read_text()
    assert "algo: ddpg" in saved_cfg and "num_envs: 4" in saved_cfg and "seed: 1" in saved_cfg
    rows = read_metrics(out)
    assert list(rows[0]) == list(DDPG_COLUMNS)
    assert [int(r["global_step"]) for r in rows] == [1000, 2000, 3000]
    assert all(r["eval_success_rate"] != "" for r in rows)
    assert np.isfinite(float(rows[-1]["critic_loss"])) and rows[-1]["actor_loss"] != ""
    assert int(rows[-1]["n_updates"]) == (3000 - 500) // 4  # one gradient step per vector step
    model = torch.load(out / "model.pt", weights_only=True)
    assert model["format"] == MODEL_FORMAT and model["algo"] == "ddpg"
    assert model["scenario"] == "env1-static" and model["obs_dim"] == 30
    # model.pt is SB3's actor network, weight for weight.
    state = torch.load(out / "checkpoint.pt", weights_only=True)
    assert state["format"] == CHECKPOINT_FORMAT and state["global_step"] == 3000
    for k, v in model["model"].items():
        assert torch.equal(v, state["policy"][f"actor.mu.{k}"]), k


def test_cli_eval_and_render_of_a_ddpg_run(tiny_run, capsys, tmp_path):
    assert cli_main(["eval", "env1-static", str(tiny_run), "--episodes", "6", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("success_rate", "collision_rate", "timeout_rate", "success_ci95", "episodes"):
        assert key in summary
    assert summary["episodes"] == 6
    png = tmp_path / "ddpg.png"
    assert cli_main(["render", "env1-static", str(tiny_run), "--out", str(png)]) == 0
    assert png.is_file()


def test_ddpg_controller_acts_continuously_within_limits(tiny_run):
    policy = load_policy(tiny_run)
    assert isinstance(policy, DDPGController)
    assert policy.env_options()["action_type"] == "continuous"
    env = DecoNavEnv("env1-static", **policy.env_options())
    assert env.action_space.shape == (2,)
    obs, info = env.reset(seed=3)
    for _ in range(50):
        action = policy.act(obs, info)
        assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
        assert env.action_space.contains(action.astype(np.float32))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    batch = policy.act_batch(np.random.default_rng(0).random((64, policy.obs_dim), np.float32))
    assert batch.shape == (64, 2) and np.all(np.abs(batch) <= 1.0)
    # The batched evaluation runs on the continuous action space by itself.
    assert evaluate("env1-static", str(tiny_run), episodes=3).episodes.outcome.shape == (3,)
    # A PPO model file is not a DDPG one.
    with pytest.raises(Exception, match="format"):
        PolicyController(tiny_run)


def test_resume_continues_identically(tmp_path):
    cfg = ddpg_config(overrides={**TINY, "total_steps": 3000, "tensorboard": False})
    straight, split = tmp_path / "straight", tmp_path / "split"
    train("env1-static", cfg, straight, progress=False)
    first = train("env1-static", cfg, split, progress=False, stop_at=1500)
    assert first.interrupted and first.global_step == 1500
    assert torch.load(split / "checkpoint.pt", weights_only=True)["global_step"] == 1500
    train("env1-static", None, split, resume=True, progress=False)
    a = torch.load(straight / "model.pt", weights_only=True)["model"]
    b = torch.load(split / "model.pt", weights_only=True)["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k

    def learning(rows):
        return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]

    assert learning(read_metrics(straight)) == learning(read_metrics(split))


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--set", "no_such_key=1"], "no_such_key"),
        (["--set", "ent_coef=0.01"], "ent_coef"),  # a PPO hyperparameter, not DDPG's
        (["--set", "learning_rate=fast"], "learning_rate"),
        (["--set", "action_noise=pink"], "action_noise"),
    ],
)
def test_bad_ddpg_config_is_one_line_and_exit_2(extra, needle, capsys, tmp_path):
    argv = ["train", "env1-static", "--algo", "ddpg", "--out", str(tmp_path / "r"), *extra]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "r").exists()


def test_config_file_of_another_algo_is_refused(capsys, tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("algo: ppo-s\n")
    argv = ["train", "env1-static", "--algo", "ddpg", "--config", str(f), "--out", str(tmp_path)]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "c.yaml" in err and "algo" in err


@pytest.mark.slow
def test_ctrl_c_saves_and_resume_finishes(tmp_path, start_cli):
    out = tmp_path / "run"
    tiny = {**TINY, "checkpoint_every": 1_000_000}
    argv = ["train", "env1-static", "--algo", "ddpg", "--steps", "1000000", "--out", str(out)]
    proc = start_cli([*argv, *sets(tiny)])
    deadline = time.time() + 600  # generous: a cold numba cache on a loaded machine is slow
    while time.time() < deadline:  # wait until a few rows are logged
        if (out / "metrics.csv").exists() and len(read_metrics(out)) >= 2:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "interrupted" in stdout
    saved = torch.load(out / "checkpoint.pt", weights_only=True)
    assert 2000 <= saved["global_step"] < 1_000_000
    assert len(read_metrics(out)) == saved["iteration"]
    assert (out / "model.pt").is_file()
    # --resume needs no --algo: the run directory says it is DDPG.
    done = start_cli(["train", "env1-static", "--resume", str(out), "--steps", "6000", "--quiet"])
    stdout, stderr = done.communicate(timeout=300)
    assert done.returncode == 0, stderr
    steps = [int(r["global_step"]) for r in read_metrics(out)]
    assert steps == sorted(steps) and steps[-1] >= max(6000, saved["global_step"])


@pytest.mark.slow
def test_ddpg_learns_env1_static(tmp_path):
    """A real threshold: the scripted goal-seeker gets 36 % here, an untrained actor 0 %."""
    cfg = ddpg_config(
        overrides={
            "total_steps": 50_000,
            "num_envs": 16,
            "eval_every": 0,
            "tensorboard": False,
            "checkpoint_every": 1_000_000,
        }
    )
    train("env1-static", cfg, tmp_path / "run", progress=False)
    held_out = evaluate("env1-static", str(tmp_path / "run"), episodes=100, seed=0)
    assert held_out.summary()["success_rate"] >= 0.5
