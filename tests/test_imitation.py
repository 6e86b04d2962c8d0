"""DAgger (``deconav imitate``) and starting PPO from a saved model (``init_model``)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from deconav.agents import checkpoint as ckpt
from deconav.agents.config import train_config
from deconav.agents.imitation import ImitationConfig, collect, episode_seeds, imitate
from deconav.agents.policy import PolicyController
from deconav.agents.ppo import train
from deconav.cli import main as cli_main
from deconav.envs import DecoNavEnv
from deconav.errors import DecoNavError
from deconav.planners.reactive import GoalSeeker

SMALL = {"hidden_sizes": [64, 64], "eval_episodes": 20, "tensorboard": False}


def student_cfg(**changes):
    return train_config("ppo-sca", overrides={**SMALL, **changes})


def test_teacher_driven_collection_labels_what_it_takes_and_discounts_returns():
    cfg = student_cfg()
    seeds = [2_000_000, 2_000_001, 2_000_002]
    data = collect("env1-static", cfg.to_dict(), GoalSeeker, None, seeds, beta=1.0, rng_seed=0)
    assert len(data["outcome"]) == len(seeds)
    n = len(data["taken"])
    assert data["obs"].shape == (n, DecoNavEnv("env1-static").observation_space.shape[0])
    label = data["cost"].argmin(-1)
    assert ((data["cost"] == 0) | (data["cost"] == 1)).all()  # one-hot: the goal seeker names one
    np.testing.assert_array_equal(label, data["taken"])  # the teacher drove
    # Replay the first episode: same actions, same scaled rewards, returns discounted to its end.
    env = DecoNavEnv("env1-static")
    obs, _ = env.reset(seed=seeds[0])
    rewards = []
    for t in range(n):
        np.testing.assert_allclose(obs, data["obs"][t], atol=1e-6)
        obs, r, term, trunc, _ = env.step(int(data["taken"][t]))
        rewards.append(r * cfg.reward_scale)
        if term or trunc:
            break
    k = len(rewards)
    np.testing.assert_allclose(data["reward"][:k], rewards, rtol=1e-5)
    expected = [sum(cfg.gamma**j * rewards[t + j] for j in range(k - t)) for t in range(k)]
    np.testing.assert_allclose(data["ret"][:k], expected, rtol=1e-4, atol=1e-4)


def test_student_driving_labels_states_the_student_reaches():
    cfg = student_cfg()
    env = DecoNavEnv("env1-static")
    from deconav.agents.networks import ActorCritic

    torch.manual_seed(0)
    agent = ActorCritic(env.observation_space.shape[0], int(env.action_space.n), cfg)
    student = {"model": agent.state_dict(), "obs_dim": env.observation_space.shape[0],
               "num_actions": int(env.action_space.n)}  # fmt: skip
    data = collect("env1-static", cfg.to_dict(), GoalSeeker, student, [2_000_000], 0.0, 0)
    with torch.no_grad():
        head, _, _ = agent.policy(torch.from_numpy(data["obs"]))
    np.testing.assert_array_equal(data["taken"], agent.greedy(head).numpy())
    seeker = GoalSeeker(env.core)
    labels = data["cost"].argmin(-1)
    assert all(seeker.act(o, {}) == lab for o, lab in zip(data["obs"], labels, strict=True))


def test_episode_seeds_are_disjoint_from_held_out_and_training_eval_sets():
    icfg = ImitationConfig(rounds=3, episodes_per_round=50, seed=2)
    seen = [s for r in range(icfg.rounds) for s in episode_seeds(icfg, r)]
    assert len(set(seen)) == len(seen)
    assert min(seen) >= 2_000_000  # held-out suites start at 0, training-time eval at 1e6


def test_dagger_student_learns_the_goal_seeker_and_resumes(tmp_path):
    """A real threshold: the goal seeker is a simple function of the observation, so after two
    rounds the student must pick its action in >= 70 % of fresh states (chance: 1 in 15; the
    misses are mostly a neighbouring turn rate, measured 75-84 %) and solve some episodes (the
    goal seeker itself solves about 30 % of env1-static; the untrained student none)."""
    cfg = student_cfg()
    out = tmp_path / "im"
    icfg = ImitationConfig(rounds=1, episodes_per_round=30, epochs=60, lr=3e-3, eval_episodes=40)
    imitate("env1-static", GoalSeeker, cfg, icfg, out, "goal-seeker", log=lambda s: None)
    state = ckpt.load(out / "checkpoint.pt", "deconav-imitation-checkpoint/1")
    assert int(state["round"]) == 0
    # Continue to round 2 (resume reads rounds from the checkpoint's config: extend it there).
    state["imitation"]["rounds"] = 2
    ckpt.save_atomic(state, out / "checkpoint.pt")
    res = imitate("env1-static", GoalSeeker, None, None, out, "goal-seeker", resume=True,
                  log=lambda s: None)  # fmt: skip
    with (out / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["round"] for r in rows] == ["0", "1"]
    assert int(rows[1]["samples"]) > int(rows[0]["samples"])
    assert res.samples == int(rows[1]["samples"])

    seeds = list(range(3_000_000, 3_000_005))
    fresh = collect("env1-static", cfg.to_dict(), GoalSeeker, None, seeds, 1.0, 0)
    policy = PolicyController(out / "model.pt")
    agreement = (policy.act_batch(fresh["obs"]) == fresh["cost"].argmin(-1)).mean()
    assert agreement >= 0.7
    assert float(rows[1]["eval_success"]) >= 0.15


def test_ppo_starts_from_init_model_and_freezes_the_actor_while_the_critic_warms_up(tmp_path):
    cfg = student_cfg(num_envs=8, n_steps=32, update_epochs=2, num_minibatches=2, eval_every=0)
    icfg = ImitationConfig(rounds=1, episodes_per_round=4, epochs=2, eval_episodes=4)
    imitate(
        "env1-static", GoalSeeker, cfg, icfg, tmp_path / "im", "goal-seeker", log=lambda s: None
    )
    start = ckpt.load(tmp_path / "im" / "model.pt", ckpt.MODEL_FORMAT)["model"]

    ppo_cfg = student_cfg(
        num_envs=8, n_steps=32, update_epochs=2, num_minibatches=2, total_steps=512,
        eval_every=0, init_model=str(tmp_path / "im"), actor_frozen_steps=10_000,
    )  # fmt: skip
    train("env1-static", ppo_cfg, tmp_path / "ppo", progress=False)
    end = ckpt.load(tmp_path / "ppo" / "model.pt", ckpt.MODEL_FORMAT)["model"]
    for k in start:
        same = torch.equal(start[k], end[k])
        if k.startswith(("actor_body", "action_head")):
            assert same, f"{k} changed while the actor was frozen"
    assert not torch.equal(start["value_head.weight"], end["value_head.weight"])


def test_init_model_of_other_observations_is_refused(tmp_path, capsys):
    cfg = student_cfg()
    icfg = ImitationConfig(rounds=1, episodes_per_round=2, epochs=1, eval_episodes=2)
    imitate(
        "env1-static", GoalSeeker, cfg, icfg, tmp_path / "im", "goal-seeker", log=lambda s: None
    )
    with pytest.raises(DecoNavError, match="init_model"):
        train("env1-static", student_cfg(beams=36, init_model=str(tmp_path / "im"), total_steps=256),
              tmp_path / "ppo", progress=False)  # fmt: skip


def test_imitate_cli_refuses_an_unknown_teacher(capsys):
    assert cli_main(["imitate", "env1-static", "--teacher", "nobody"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--teacher" in err[0]
