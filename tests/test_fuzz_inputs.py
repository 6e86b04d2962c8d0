"""Fuzzing the inputs users hand deconav: scenario, map_server and config files, command-line
values and model files, each a random mutation of a valid one.

The only allowed outcomes are success or a :class:`~deconav.errors.DecoNavError` whose message is
one line naming the file or the field (from the CLI: exit status 2 and one line on stderr), each
within 30 s. Bounded: 12 to 40 examples per input kind, under a minute in all on a quiet core.
"""

from __future__ import annotations

import copy
import io
import itertools
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from deconav.cli import main
from deconav.envs import DecoNavVectorEnv
from deconav.envs.scenario import load_scenario
from deconav.errors import DecoNavError
from deconav.sim.grid import load_map_server

MODEL = Path(__file__).resolve().parents[1] / "models" / "env1-static" / "ppo-s" / "model.pt"
SLOW = 30.0  # seconds: nothing may take longer
#: DECONAV_FUZZ_SCALE=20 runs 20 times the examples, freshly random (a deeper search by hand).
SCALE = int(os.environ.get("DECONAV_FUZZ_SCALE", "1"))
FUZZ = settings(
    max_examples=40 * SCALE,
    deadline=None,
    derandomize=SCALE == 1,  # the suite's examples are the same every run: failures reproduce
    phases=[Phase.explicit, Phase.generate],  # no shrinking: it can take many minutes here
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
_counter = itertools.count()

SCENARIO: dict[str, Any] = {
    "name": "fuzz",
    "map": {
        "resolution": 0.1,
        "bounds": [-2.0, -2.0, 2.0, 2.0],
        "shapes": [
            {"type": "rectangle", "center": [0.0, 1.95], "size": [4.0, 0.1]},
            {"type": "rectangle", "center": [0.0, -1.95], "size": [4.0, 0.1]},
            {"type": "segment", "start": [1.95, -2.0], "end": [1.95, 2.0], "thickness": 0.1},
            {"type": "polygon", "points": [[-2, -2], [-1.9, -2], [-1.9, 2], [-2, 2]]},
            {"type": "circle", "center": [0.8, 0.8], "radius": 0.2},
        ],
    },
    "robot": {"collision_radius": 0.2, "v_max": 0.22, "w_max": 2.84},
    "lidar": {"beams": 24, "range_min": 0.12, "range_max": 3.5, "noise_std": 0.01},
    "episode": {"dt": 0.2, "max_steps": 50, "min_goal_distance": 1.0, "spawn_clearance": 0.3,
                "start_regions": [[-1.5, -1.5, 0.0, 0.0]], "goal_regions": [[0.0, -1.5, 1.5, 0.0]]},
    "moving_obstacles": [
        {"motion": "bounce", "radius": 0.15, "speed": [0.1, 0.3], "count": 2},
        {"motion": "patrol", "radius": 0.1, "speed": 0.2, "waypoints": [[-1, 1], [0, 1]]},
        {"motion": "wander", "radius": 0.1, "appear": [0, 10]},
    ],
    "reward": "default",
}  # fmt: skip

# Values a hostile or careless user writes: wrong types, signs, scales and specials.
HOSTILE = st.one_of(
    st.sampled_from(
        [0, -1, 1, 2, 1e-9, 1e-6, 1e9, 10**12, -5e5, math.inf, -math.inf, math.nan, True, None,
         "", "abc", "1e-3", [], {}, [1], [1, 2], [1, 2, 3, 4], [[0, 0], [1, 1]], {"a": 1}, 0.5,
         100000, 100000000, "../../etc/passwd", "floor.yaml", "patrol", "raw"]
    ),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)  # fmt: skip


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every place in a nested dict/list document, as key/index tuples."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def mutated(draw, document: dict) -> dict:
    """``document`` with one to three random changes: a value replaced, a key removed or an
    unknown key added, somewhere in the tree."""
    doc = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        places = _paths(doc)
        if not places:
            break
        place = draw(st.sampled_from(places))
        parent = doc
        for key in place[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add"]))
        if action == "replace":
            parent[place[-1]] = draw(HOSTILE)
        elif action == "delete":
            del parent[place[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["typo", "mode", "resolution", "extends", "image"]))] = (
                draw(HOSTILE)
            )
    return doc


def _dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


@st.composite
def text_damage(draw, text: str) -> str:
    """``text`` cut short, or with a few characters inserted (YAML syntax, specials)."""
    if draw(st.booleans()):
        return text[: draw(st.integers(0, len(text)))]
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(text)))
        bit = draw(st.sampled_from(["[", "]", "{", ":", "-", "&a", "*a", "!!python/object", "\t",
                                     "\x00", "%", "'", '"', "\n  ", "1e", "e5", "|", "?"]))  # fmt: skip
        text = text[:at] + bit + text[at:]
    return text


def _allowed(exc: BaseException, names: tuple[str, ...]) -> None:
    """A DecoNavError with a one-line message naming one of ``names``; anything else fails."""
    if not isinstance(exc, DecoNavError):
        raise exc
    message = str(exc)
    assert "\n" not in message, message
    assert any(n in message for n in names), message


def _timed(fn, *args):
    t0 = time.perf_counter()
    try:
        return fn(*args)
    finally:
        assert time.perf_counter() - t0 < SLOW, f"{fn.__name__} took over {SLOW} s"


def _new_dir(factory) -> Path:
    return factory.mktemp(f"fuzz{next(_counter)}")


def _use_scenario(path: Path) -> None:
    """Load a scenario and, if it loads, run two envs a few steps: no later surprises."""
    load_scenario(str(path))
    env = DecoNavVectorEnv(str(path), num_envs=2, seed=0)
    env.reset()
    for _ in range(3):
        env.step(env.action_space.sample())


@FUZZ
@given(doc=mutated(SCENARIO))
def test_mutated_scenarios(tmp_path_factory, doc):
    path = _new_dir(tmp_path_factory) / "scenario.yaml"
    path.write_text(_dump(doc))
    try:
        _timed(_use_scenario, path)
    except Exception as exc:
        _allowed(exc, ("scenario.yaml",))


@settings(FUZZ, max_examples=25 * SCALE)
@given(text=text_damage(_dump(SCENARIO)))
def test_damaged_scenario_text(tmp_path_factory, text):
    path = _new_dir(tmp_path_factory) / "scenario.yaml"
    path.write_text(text)
    try:
        _timed(load_scenario, str(path))
    except Exception as exc:
        _allowed(exc, ("scenario.yaml",))


MAP_SERVER = {"image": "m.pgm", "resolution": 0.05, "origin": [-1.0, -1.0, 0.0], "negate": 0,
              "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}  # fmt: skip


def _pgm() -> bytes:
    from PIL import Image

    img = np.full((40, 40), 254, np.uint8)
    img[:2], img[-2:], img[:, :2], img[:, -2:] = 0, 0, 0, 0
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PPM")
    return buf.getvalue()


@st.composite
def image_damage(draw, data: bytes) -> bytes:
    kind = draw(st.sampled_from(["keep", "cut", "flip", "header"]))
    if kind == "cut":
        return data[: draw(st.integers(0, len(data)))]
    if kind == "flip":
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            out[draw(st.integers(0, len(out) - 1))] = draw(st.integers(0, 255))
        return bytes(out)
    if kind == "header":
        w, h = (
            draw(st.sampled_from([0, 1, 2, 40, 5000, 13000, 100000])),
            draw(st.integers(0, 10**5)),
        )
        return f"P5\n{w} {h}\n{draw(st.sampled_from([1, 255, 65535, 0]))}\n".encode() + data[15:]
    return data


@FUZZ
@given(doc=mutated(MAP_SERVER), image=image_damage(_pgm()))
def test_mutated_map_server_files(tmp_path_factory, doc, image):
    folder = _new_dir(tmp_path_factory)
    (folder / "m.pgm").write_bytes(image)
    (folder / "m.yaml").write_text(_dump(doc))
    try:
        _timed(load_map_server, folder / "m.yaml")
    except Exception as exc:
        _allowed(exc, ("m.yaml",))


CONFIG = {"num_envs": 2, "n_steps": 16, "lr": 3e-4, "gamma": 0.99, "hidden_sizes": [32, 32],
          "activation": "tanh", "reward_options": {"c_progress": 5.0}, "target_kl": 0.03,
          "eval_episodes": 2, "beams": 24, "frame_stack": 1, "action_type": "discrete"}  # fmt: skip


@FUZZ
@given(doc=mutated(CONFIG))
def test_mutated_config_files(tmp_path_factory, doc):
    from deconav.agents.config import train_config

    path = _new_dir(tmp_path_factory) / "config.yaml"
    path.write_text(_dump(doc))
    try:
        _timed(train_config, "ppo-s", path)
    except Exception as exc:
        _allowed(exc, ("config.yaml",))


def _cli(argv: list[str], capsys) -> None:
    t0 = time.perf_counter()
    code = main(argv)
    assert time.perf_counter() - t0 < SLOW, argv
    err = capsys.readouterr().err.strip()
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert err.count("\n") == 0 and "Traceback" not in err, (argv, err)
        assert err.startswith("deconav"), err


NUMBER = st.one_of(
    st.integers(-3, 3).map(str),
    st.sampled_from(["-1", "0", "abc", "", "2.5", "1e3", "0x10", "9" * 30, "-0", " 1", "nan"]),
)
PLACE = st.sampled_from(["new/x", "afile", "afile/x", ".", "deep/a/b/c"])


@settings(FUZZ, max_examples=30 * SCALE)
@given(
    command=st.sampled_from(["eval", "render"]),
    seed=NUMBER,
    episodes=NUMBER,
    workers=st.sampled_from(["1", "0", "-2", "x", "1"]),
    controller=st.sampled_from(["goal-seeker", "astar", "nobody", "runs/none", "MODEL", "."]),
    shield=st.sampled_from(
        [
            [],
            ["--shield"],
            ["--shield-option", "horizon=abc"],
            ["--shield-option", "beam=5"],
            ["--shield-option", "growth=-1"],
            ["--shield-option", "x"],
        ]
    ),  # fmt: skip
    place=PLACE,
    suffix=st.sampled_from([".png", ".md", ""]),  # a GIF's success is slow (frame per step)
)
def test_random_cli_values(
    tmp_path_factory, monkeypatch, capsys, command, seed, episodes, workers, controller, shield,
    place, suffix,
):  # fmt: skip
    folder = _new_dir(tmp_path_factory)
    (folder / "afile").write_text("x")
    monkeypatch.chdir(folder)
    controller = str(MODEL) if controller == "MODEL" else controller
    out = place + suffix
    argv = [command, "env1-static", controller, "--seed", seed, *shield]
    if command == "eval":
        argv += ["--episodes", episodes, "--workers", workers, "--report", out]
    else:
        argv += ["--out", out]
    _cli(argv, capsys)


BAD_TRAIN = {
    "seed": ["-1", "abc", "", "2.5", "9" * 30, "nan"],
    "steps": ["0", "-5", "abc", "1e3"],
    "setting": ["lr=abc", "num_envs=0", "gamma=2", "beams=100000000", "hidden_sizes=[]",
                "nope=1", "num_envs", "frame_stack=-1", "action_type=raw", "reward=nothing"],
    "place": ["afile", "afile/x"],
}  # fmt: skip
GOOD_TRAIN = {"seed": ["0", "7"], "steps": ["64"], "setting": ["lr=1e-3", "n_steps=8"],
              "place": ["new/x", "deep/a/b"]}  # fmt: skip


@settings(FUZZ, max_examples=12 * SCALE)
@given(
    bad=st.sampled_from(sorted(BAD_TRAIN)),
    draws=st.fixed_dictionaries(
        {k: st.sampled_from(GOOD_TRAIN[k] + BAD_TRAIN[k]) for k in BAD_TRAIN}
    ),
    worst=st.data(),
)
def test_random_train_values(tmp_path_factory, monkeypatch, capsys, bad, draws, worst):
    """At least one value is bad in every example, so each must be refused at the start (a
    training that starts is the training tests' business, and takes a minute here)."""
    folder = _new_dir(tmp_path_factory)
    (folder / "afile").write_text("x")
    monkeypatch.chdir(folder)
    values = {**draws, bad: worst.draw(st.sampled_from(BAD_TRAIN[bad]))}
    argv = ["train", "env1-static", "--quiet", "--seed", values["seed"], "--steps",
            values["steps"], "--out", values["place"], "--set", "num_envs=2", "--set",
            "eval_episodes=1", "--set", "tensorboard=false", "--set", values["setting"]]  # fmt: skip
    t0 = time.perf_counter()
    assert main(argv) == 2, argv
    assert time.perf_counter() - t0 < SLOW, argv
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err and err.startswith("deconav"), err


def _corruptions():
    saved = torch.load(MODEL, weights_only=True)
    keys = sorted(saved)
    weights = sorted(saved["model"])
    return st.one_of(
        st.tuples(st.just("drop"), st.sampled_from(keys)),
        st.tuples(st.just("set"), st.sampled_from(keys), HOSTILE),
        st.tuples(
            st.just("weight"),
            st.sampled_from(weights),
            st.sampled_from([math.nan, math.inf, "shape", "dtype", "drop"]),
        ),  # fmt: skip
        st.tuples(st.just("bytes"), st.integers(0, 10**6), st.integers(0, 255)),
        st.tuples(st.just("cut"), st.integers(0, 10**6)),
    )


def _corrupt(change: tuple, path: Path) -> None:
    kind = change[0]
    if kind in ("bytes", "cut"):
        data = bytearray(MODEL.read_bytes())
        at = change[1] % len(data)
        if kind == "cut":
            data = data[:at]
        else:
            data[at] = change[2]
        path.write_bytes(bytes(data))
        return
    saved = torch.load(MODEL, weights_only=True)
    if kind == "drop":
        del saved[change[1]]
    elif kind == "set":
        saved[change[1]] = change[2]
    else:
        _, name, how = change
        if how == "drop":
            del saved["model"][name]
        elif how == "shape":
            saved["model"][name] = torch.zeros(3, 5)
        elif how == "dtype":
            saved["model"][name] = saved["model"][name].to(torch.int32)
        else:
            saved["model"][name].view(-1)[0] = how
    torch.save(saved, path)


@settings(FUZZ, max_examples=30 * SCALE)
@given(change=_corruptions(), command=st.sampled_from(["eval", "render"]))
def test_corrupted_model_files(tmp_path_factory, capsys, change, command):
    folder = _new_dir(tmp_path_factory)
    path = folder / "model.pt"
    try:
        _corrupt(change, path)
    except (TypeError, ValueError, RuntimeError, AttributeError, IndexError):
        return  # torch refused to save this value: nothing to load
    argv = [command, "env1-static", str(path)]
    argv += ["--episodes", "1"] if command == "eval" else ["--out", str(folder / "e.png")]
    _cli(argv, capsys)


if __name__ == "__main__":  # pragma: no cover
    pytest.main([__file__, "-q", "-p", "no:xdist"])
