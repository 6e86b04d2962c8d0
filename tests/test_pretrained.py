"""The shipped pretrained models: complete, traceable, loadable, and as good as their record."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from deconav.agents.policy import load_policy
from deconav.evaluation.evaluate import evaluate

MODELS = Path(__file__).resolve().parent.parent / "models"
SCENARIOS = ("env1-static", "env1-dynamic", "env2-static", "env2-dynamic")
VARIANTS = ("ppo", "ppo-s", "ppo-sc", "ppo-sa", "ppo-sca", "ddpg")


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_every_pretrained_model_is_complete_and_traceable(scenario, variant):
    d = MODELS / scenario / variant
    for name in ("model.pt", "config.yaml", "metrics.csv", "eval.json", "info.json"):
        assert (d / name).is_file(), d / name
    info = json.loads((d / "info.json").read_text())
    assert info["scenario"] == scenario and info["algo"] == variant and info["seed"] == 0
    assert len(info["commit"]) == 40
    assert info["train_command"].startswith(f"deconav train {scenario} --algo {variant} ")
    summary = json.loads((d / "eval.json").read_text())
    assert summary["episodes"] == 1000 and summary["scenario"] == scenario
    policy = load_policy(d)
    assert policy.scenario == scenario
    assert (d / "model.pt").stat().st_size < 400_000  # small enough to keep in the repository


def test_pretrained_ppo_s_does_what_its_record_says():
    """The README's main job shows this model: its success on held-out episodes is re-measured
    (the first 200 of the recorded 1000-episode suite) and must agree with the record."""
    d = MODELS / "env1-static" / "ppo-s"
    recorded = json.loads((d / "eval.json").read_text())["success_rate"]
    ev = evaluate("env1-static", str(d), episodes=200, seed=0)
    assert ev.summary()["success_rate"] >= recorded - 0.05
    assert recorded >= 0.9


@pytest.mark.parametrize("variant", ["ppo-sca-lookahead", "ppo-sca-lookahead-tracker"])
@pytest.mark.parametrize("scenario", ["env1-dynamic", "env2-dynamic"])
def test_lookahead_models_are_traceable_and_see_what_their_config_says(scenario, variant):
    d = MODELS / scenario / variant
    for name in ("model.pt", "config.yaml", "metrics.csv", "eval.json", "info.json"):
        assert (d / name).is_file(), d / name
    info = json.loads((d / "info.json").read_text())
    assert info["scenario"] == scenario and info["seed"] == 0 and len(info["commit"]) == 40
    horizon = {"env1-dynamic": 10, "env2-dynamic": 20}[scenario]
    assert f"--set action_lookahead={horizon}" in info["train_command"]
    summary = json.loads((d / "eval.json").read_text())
    assert summary["episodes"] == 1000 and summary["scenario"] == scenario
    assert summary["controller"] == f"models/{scenario}/{variant}"
    options = load_policy(d).env_options()
    assert options["action_lookahead"] == horizon
    for name in ("lookahead_turnback", "lookahead_reflect"):
        assert options.get(name, False) == (name in info["train_command"])
    # The tracker-trained models read the lidar tracker's tracks, the others the true discs.
    source = "tracker" if variant.endswith("-tracker") else "truth"
    assert options["obstacle_source"] == source
    assert ("--set obstacle_source=tracker" in info["train_command"]) == (source == "tracker")


def test_the_lookahead_policy_does_what_its_record_says_on_env1_dynamic():
    """The policy alone (no shield) above 90 % on env1-dynamic: re-measured on the first 200
    episodes of its recorded 1000-episode suite."""
    d = MODELS / "env1-dynamic" / "ppo-sca-lookahead"
    recorded = json.loads((d / "eval.json").read_text())["success_rate"]
    assert recorded >= 0.9
    ev = evaluate("env1-dynamic", str(d), episodes=200, seed=0)
    assert ev.summary()["success_rate"] >= recorded - 0.05


@pytest.mark.slow
def test_the_env2_lookahead_policy_does_what_its_record_says():
    """The 4 s turn-back, reflecting lookahead policy, alone, on the first 200 episodes of its
    recorded 1000-episode suite (90.4 % over the 1000 when trained, 90.3 % re-measured after the
    turn-back fix): catches any change to the observation it was trained on."""
    d = MODELS / "env2-dynamic" / "ppo-sca-lookahead"
    recorded = json.loads((d / "eval.json").read_text())["success_rate"]
    assert recorded >= 0.9
    ev = evaluate("env2-dynamic", str(d), episodes=200, seed=0)
    assert ev.summary()["success_rate"] >= recorded - 0.08


def test_the_generalist_is_traceable_and_drives_held_out_floors_as_recorded():
    """The generalist (issue 23): trained on generated floors only, in three phases on
    site-dynamic (true movers; + the scan in the lookahead; + movers from the lidar tracker),
    each from the weights of the one before and traceable, all of them within 2 h of training; its record on held-out floors (seeds from
    1e9) re-measured on the first 40 episodes; its observation uses one goal scale on every
    map, the path hint of the known plan and the lidar tracker."""
    from deconav.envs.sites import HELD_OUT_SEED

    sites = MODELS / "sites"
    chain = ["generalist-phase1", "generalist-phase2", "generalist"]
    seeds, wall = [0, 1, 4], 0
    for k, name in enumerate(chain):
        info = json.loads((sites / name / "info.json").read_text())
        assert info["scenario"] == "site-dynamic" and info["seed"] == seeds[k], name
        assert len(info["commit"]) == 40
        assert info["train_command"].startswith("deconav train site-dynamic --algo ppo-sca ")
        wall += info["train_wall_time_s"]
        if k:
            config = yaml.safe_load((sites / name / "config.yaml").read_text())
            # (phase 3 ran when phase 2 was models/sites/generalist: its config says so)
            assert Path(config["init_model"]).parent.name in (chain[k - 1], "generalist"), name
    assert wall <= 2 * 3600
    d = sites / "generalist"
    policy = load_policy(d)
    record = json.loads((d / "eval.json").read_text())
    assert record["scenario"] == "site-static" and record["seed"] >= HELD_OUT_SEED
    options = policy.env_options()
    assert options["goal_scale"] == 10.0 and options["path_hint"] and options["action_lookahead"]
    assert options["lookahead_scan"] and options["obstacle_source"] == "tracker"
    ev = evaluate("site-static", str(d), episodes=40, seed=record["seed"])
    assert ev.summary()["success_rate"] >= record["success_rate"] - 0.15


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["env1-dynamic", "env2-dynamic"])
def test_the_tracker_trained_lookahead_policies_do_what_their_record_says(scenario):
    """The policies trained on the lidar tracker's output (``obstacle_source: tracker``), on
    the first 200 episodes of their recorded 1000-episode suite: catches any change to the
    tracker or to the observation they were trained on."""
    d = MODELS / scenario / "ppo-sca-lookahead-tracker"
    recorded = json.loads((d / "eval.json").read_text())["success_rate"]
    assert recorded >= {"env1-dynamic": 0.9, "env2-dynamic": 0.85}[scenario]  # issue 24's bars
    ev = evaluate(scenario, str(d), episodes=200, seed=0)
    assert ev.summary()["success_rate"] >= recorded - 0.08
