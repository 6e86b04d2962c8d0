"""The trainer end to end: learning, checkpoints, resume, Ctrl-C, bad input, the Controller."""

from __future__ import annotations

import csv
import json
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from deconav.agents.config import train_config
from deconav.agents.policy import PolicyController
from deconav.agents.ppo import train
from deconav.agents.run_log import METRIC_COLUMNS
from deconav.cli import main as cli_main
from deconav.envs import DecoNavEnv
from deconav.evaluation.evaluate import evaluate
from deconav.evaluation.rollout import run_episode

TINY = {
    "num_envs": 8,
    "n_steps": 32,
    "hidden_sizes": [32, 32],
    "update_epochs": 2,
    "num_minibatches": 2,
    "eval_episodes": 8,
    "eval_every": 512,
    "tensorboard": False,
}

# Columns that measure time, not learning: they differ between two identical runs.
TIMING = {"wall_time", "steps_per_second", "rollout_seconds", "update_seconds"}


def tiny(algo: str = "ppo-sca", steps: int = 6 * 256, **changes) -> object:
    return train_config(algo, overrides={**TINY, "total_steps": steps, **changes})


def read_metrics(out: Path) -> list[dict[str, str]]:
    with (out / "metrics.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def learning_rows(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def state_dict(out: Path) -> dict[str, torch.Tensor]:
    return torch.load(out / "model.pt", weights_only=True)["model"]


@pytest.mark.parametrize("algo", ["ppo", "ppo-s", "ppo-sc", "ppo-sa", "ppo-sca"])
def test_every_variant_trains_and_writes_its_outputs(tmp_path, algo):
    out = tmp_path / algo
    result = train("env1-static", tiny(algo), out, progress=False)
    assert result.global_step == 6 * 256
    rows = read_metrics(out)
    assert len(rows) == 6
    assert list(rows[0]) == list(METRIC_COLUMNS)
    assert all(np.isfinite(float(r["loss"])) for r in rows)
    has_ca = algo in ("ppo-sc", "ppo-sca")
    has_aux = algo in ("ppo-sa", "ppo-sca")
    assert (float(rows[-1]["ca_value_loss"]) > 0) == has_ca
    assert (float(rows[-1]["aux_loss"]) != 0) == has_aux
    if algo == "ppo":  # base reward: no shaping terms at all
        assert all(float(r["reward_progress"]) == 0.0 for r in rows)
    else:
        assert any(float(r["reward_progress"]) != 0.0 for r in rows)
    assert rows[-1]["eval_success_rate"] != ""  # the final evaluation always runs
    for name in ("config.yaml", "checkpoint.pt", "model.pt"):
        assert (out / name).is_file()


def test_resume_continues_identically(tmp_path):
    cfg = tiny("ppo-sca", steps=6 * 256)
    straight, split = tmp_path / "straight", tmp_path / "split"
    train("env1-static", cfg, straight, progress=False)
    first = train("env1-static", cfg, split, progress=False, max_iterations=3)
    assert first.global_step == 3 * 256
    # A run that crashed after its checkpoint may have written more rows; resume drops them.
    with (split / "metrics.csv").open("a") as f:
        f.write("4," + ",".join(["999"] * (len(METRIC_COLUMNS) - 1)) + "\n")
    train("env1-static", None, split, resume=True, progress=False)
    a, b = state_dict(straight), state_dict(split)
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert learning_rows(read_metrics(straight)) == learning_rows(read_metrics(split))


@pytest.mark.parametrize(
    "algo, changes",
    [
        ("ppo-sca", {}),  # credit assignment and auxiliary heads: every loss term
        ("ppo-s", {"action_type": "continuous"}),
        ("ppo-s", {"target_kl": 1e-7}),  # early stops, with the critic's half in flight
    ],
)
def test_two_update_threads_train_bitwise_like_one(tmp_path, monkeypatch, algo, changes):
    import deconav.agents.ppo as ppo

    threads = set()
    critic_backward = ppo._critic_backward

    def recording(*args):
        threads.add(threading.current_thread().name)
        return critic_backward(*args)

    monkeypatch.setattr(ppo, "_critic_backward", recording)
    runs = {}
    for n in (1, 2):
        out = tmp_path / str(n)
        train(
            "env1-static",
            tiny(algo, steps=4 * 256, update_threads=n, **changes),
            out,
            progress=False,
        )
        runs[n] = (state_dict(out), learning_rows(read_metrics(out)))
    assert any(name.startswith("deconav-critic") for name in threads)  # the split really ran
    assert threading.current_thread().name in threads
    (a, rows_a), (b, rows_b) = runs[1], runs[2]
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert rows_a == rows_b
    if "target_kl" in changes:
        assert any(int(r["epochs_done"]) < TINY["update_epochs"] for r in rows_a)


def test_checkpoint_is_loaded_weights_only_and_refuses_foreign_files(tmp_path, capsys):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=256), out, progress=False)
    (out / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert cli_main(["train", "env1-static", "--resume", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "checkpoint.pt" in err[0] and "not a readable checkpoint" in err[0]
    # A model file is not a checkpoint either (and vice versa).
    (out / "checkpoint.pt").write_bytes((out / "model.pt").read_bytes())
    assert cli_main(["train", "env1-static", "--resume", str(out)]) == 2
    assert "format" in capsys.readouterr().err


def test_resume_refuses_another_scenario(tmp_path, capsys):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=256), out, progress=False, max_iterations=1)
    assert cli_main(["train", "env2-static", "--resume", str(out)]) == 2
    assert "scenario" in capsys.readouterr().err


def test_mismatched_model_is_a_clear_error(tmp_path, capsys):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=256), out, progress=False)
    saved = torch.load(out / "model.pt", weights_only=True)
    saved["config"]["hidden_sizes"] = [64, 64]  # weights no longer fit the config
    torch.save(saved, out / "model.pt")
    assert cli_main(["eval", "env1-static", str(out), "--episodes", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "model.pt" in err and "does not match" in err and len(err.splitlines()) == 1


def test_training_steps_the_simulator_on_its_own_thread_and_restores_the_pool(tmp_path):
    """Two runs side by side must not fight over the cores: the simulator steps on the calling
    thread while training (``sim_threads: 1``), and the pool's size is back afterwards."""
    import numba

    from deconav.envs import vector_env

    built = []
    original = vector_env.DecoNavVectorEnv.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        built.append(self.core.sim._serial)

    before = numba.get_num_threads()
    vector_env.DecoNavVectorEnv.__init__ = spy
    try:
        train(
            "env1-static",
            tiny("ppo-s", steps=256, num_envs=32, n_steps=8),
            tmp_path,
            progress=False,
        )
    finally:
        vector_env.DecoNavVectorEnv.__init__ = original
    assert built == [True]  # 32 envs would use the pool otherwise
    assert numba.get_num_threads() == before


def test_model_on_other_observations_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=256, beams=12), out, progress=False)
    # The model records its beams, so evaluation builds 12-beam observations itself...
    assert evaluate("env1-static", str(out), episodes=2).episodes.outcome.shape == (2,)
    # ...but a controller built for an env with other observations is refused.
    env = DecoNavEnv("env1-static")
    with pytest.raises(Exception, match="obs_dim"):
        PolicyController(out).check_env(env.observation_space.shape[0], "env1-static")


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["train", "env1-static", "--algo", "ppo-x"], "algo"),
        (["train", "env1-static", "--set", "no_such_key=1"], "no_such_key"),
        (["train", "env1-static", "--set", "lr=fast"], "lr"),
        (["train", "env1-static", "--set", "sim_threads=0"], "sim_threads"),
        (["train", "env1-static", "--set", "update_threads=3"], "update_threads"),
        (["train", "no-such-scenario", "--steps", "256"], "no-such-scenario"),
        (["eval", "env1-static", "/no/such/run"], "/no/such/run"),
    ],
)
def test_bad_training_input_is_one_line_and_exit_2(argv, needle, capsys, tmp_path):
    assert cli_main([*argv, *(["--out", str(tmp_path / "r")] if argv[0] == "train" else [])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_config_file_and_overrides_reach_the_run(tmp_path):
    cfg_file = tmp_path / "my.yaml"
    cfg_file.write_text("num_envs: 4\nn_steps: 16\nhidden_sizes: [16]\ntensorboard: false\n")
    out = tmp_path / "run"
    code = cli_main(
        ["train", "env1-static", "--algo", "ppo-sc", "--config", str(cfg_file), "--steps", "64",
         "--set", "ca_segments=3", "--set", "eval_episodes=2", "--out", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0
    saved = (out / "config.yaml").read_text()
    assert "ca_segments: 3" in saved and "num_envs: 4" in saved and "algo: ppo-sc" in saved


def test_policy_controller_drives_single_env_like_batched_eval(tmp_path):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=512), out, progress=False)
    batched = evaluate("env1-static", str(out), episodes=6, seed=40).episodes
    policy = PolicyController(out)
    env = DecoNavEnv("env1-static", **policy.env_options())
    for k, seed in enumerate(range(40, 46)):
        result = run_episode(env, policy, seed=seed)
        assert result.steps == batched.steps[k]
        assert result.path_length == pytest.approx(batched.path_length[k])


def test_tensorboard_events_are_written(tmp_path, tensorboard_scalars):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=256, tensorboard=True), out, progress=False)
    scalars = tensorboard_scalars(out / "tb")  # read back: an empty events file fails here
    rows = read_metrics(out)
    assert [step for step, _ in scalars["train/wall_time"]] == [int(r["global_step"]) for r in rows]
    assert [v for _, v in scalars["train/wall_time"]] == pytest.approx(
        [float(r["wall_time"]) for r in rows], rel=1e-5
    )


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_saves_and_resume_finishes(tmp_path, start_cli, sig):
    out = tmp_path / "run"
    sets = [x for k, v in TINY.items() for x in ("--set", f"{k}={v}".replace("'", ""))]
    proc = start_cli(["train", "env1-static", "--steps", "200000", "--out", str(out), *sets])
    deadline = time.time() + 600  # generous: a cold numba cache on a loaded machine is slow
    while time.time() < deadline:  # wait until a few iterations are logged
        if (out / "metrics.csv").exists() and len(read_metrics(out)) >= 3:
            break
        time.sleep(0.2)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "interrupted" in stdout
    saved = torch.load(out / "checkpoint.pt", weights_only=True)
    assert 0 < saved["global_step"] < 200_000
    assert len(read_metrics(out)) == saved["iteration"]
    # With or without the scenario: the run directory knows it (`deconav reproduce` omits it).
    scenario = ["env1-static"] if sig == signal.SIGINT else []
    done = start_cli(["train", *scenario, "--resume", str(out), "--steps", "4096", "--quiet"])
    stdout, stderr = done.communicate(timeout=300)
    assert done.returncode == 0, stderr
    steps = [int(r["global_step"]) for r in read_metrics(out)]
    assert steps == sorted(steps) and steps[-1] >= max(4096, saved["global_step"])


@pytest.mark.slow
def test_ppo_s_learns_env1_static(tmp_path):
    """A real threshold: the scripted goal-seeker gets 36 % here, an untrained policy 0 %."""
    cfg = train_config(
        "ppo-s",
        overrides={"total_steps": 300_000, "eval_every": 0, "tensorboard": False, "seed": 0},
    )
    result = train("env1-static", cfg, tmp_path / "run", progress=False)
    held_out = evaluate("env1-static", str(tmp_path / "run"), episodes=200, seed=0)
    assert result.final_eval is not None
    assert held_out.summary()["success_rate"] >= 0.7


def test_sb3_ppo_runs_on_the_batched_env():
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    from deconav.agents.sb3_vec_env import SB3VecEnv
    from deconav.envs import DecoNavVectorEnv

    venv = SB3VecEnv(DecoNavVectorEnv("env1-static", 4, seed=0), seed=0)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))  # no /tmp/SB3-<date> directory
    model.learn(256)
    assert model.num_timesteps == 256
    # Truncation is reported the SB3 way, so SB3 bootstraps it.
    venv.reset()
    infos_seen = []
    for _ in range(450):
        _, _, dones, infos = venv.step(np.full(4, 2))  # stand still: every episode times out
        infos_seen += [i for i, d in zip(infos, dones, strict=True) if d]
    assert infos_seen and all(i["TimeLimit.truncated"] for i in infos_seen)
    assert all(i["terminal_observation"].shape == venv.observation_space.shape for i in infos_seen)


def test_eval_report_has_rates_curve_and_command(tmp_path, capsys):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=512), out, progress=False)
    report = tmp_path / "report.md"
    code = cli_main(
        ["eval", "env1-static", str(out), "--episodes", "20", "--report", str(report), "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    text = report.read_text()
    assert f"| success | {100 * summary['success_rate']:.1f} %" in text
    assert "Wilson" in text and "deconav eval env1-static" in text
    assert (tmp_path / "report-curve.png").is_file()


def test_continuous_ppo_trains_and_acts_within_limits(tmp_path):
    out = tmp_path / "run"
    cfg = tiny("ppo-s", steps=512, action_type="continuous")
    train("env1-static", cfg, out, progress=False)
    policy = PolicyController(out)
    env = DecoNavEnv("env1-static", **policy.env_options())
    assert env.action_space.shape == (2,)
    obs, info = env.reset(seed=0)
    for _ in range(20):
        action = policy.act(obs, info)
        assert env.action_space.contains(action.astype(np.float32))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    saved = torch.load(out / "model.pt", weights_only=True)
    assert "log_std" in saved["model"]


def test_best_evaluated_policy_is_kept(tmp_path):
    out = tmp_path / "run"
    train("env1-static", tiny("ppo-s", steps=6 * 256, eval_every=256), out, progress=False)
    evals = [(int(r["global_step"]), float(r["eval_success_rate"])) for r in read_metrics(out)]
    best = torch.load(out / "best.pt", weights_only=True)
    top = max(rate for _, rate in evals)
    assert best["eval_success"] == pytest.approx(top)
    first_top = next(step for step, rate in evals if rate == top)
    assert best["global_step"] == first_top  # ties keep the earliest
    assert PolicyController(out / "best.pt").obs_dim == best["obs_dim"]
