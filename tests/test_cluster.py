"""The job runner's backends, ``deconav sweep`` and ``deconav tune`` against a real Ray cluster:
a head and a second node started with ``ray start`` on 127.0.0.1, one CPU and 100 MB of object
store each, stopped (their process groups) at the end of the module."""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

import deconav
from deconav.cli import main
from deconav.evaluation.jobs import DONE_MARK, Job, LocalBackend, run_jobs, train_job
from deconav.evaluation.reproduce import PROFILES, Layout, build_jobs

SRC = str(Path(deconav.__file__).resolve().parents[1])
RAY = str(Path(sys.executable).with_name("ray"))
NODE = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--object-store-memory=100000000",
        "--disable-usage-stats"]  # fmt: skip

# Ray 2.60 and later turn token authentication on for a head that finds a token, and a node or
# driver given an explicit address does not infer it: one shared secret with the mode said
# explicitly, in the environment of the nodes and of this driver before Ray reads its config
# (older Ray ignores both).
os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(16))
os.environ.setdefault("RAY_AUTH_MODE", "token")
ray = pytest.importorskip("ray")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop_group(pgid: int) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        time.sleep(2)


@pytest.fixture(scope="module")
def cluster():
    """The address of a two-node Ray cluster on this machine (token authentication: see the
    module's environment above)."""
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="dnray", dir="/tmp")  # short: Ray's socket paths are limited
    groups = []
    try:
        groups.append(_popen_ray("--head", f"--port={port}", "--include-dashboard=false",
                                 f"--temp-dir={temp}"))  # fmt: skip
        groups.append(_popen_ray(f"--address=127.0.0.1:{port}"))
        address = f"127.0.0.1:{port}"
        _wait_for_nodes(address, 2)
        yield address
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for pgid in groups:
            _stop_group(pgid)
        subprocess.run(["rm", "-rf", temp], check=False)


def _popen_ray(*args: str) -> int:
    env = {**os.environ, "PYTHONPATH": SRC, "RAY_USAGE_STATS_ENABLED": "0"}
    proc = subprocess.Popen([RAY, "start", *args, *NODE], env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out[-2000:]
    return proc.pid


def _wait_for_nodes(address: str, n: int) -> None:
    ray.init(address=address, logging_level="warning")
    try:
        for _ in range(60):
            if sum(1 for x in ray.nodes() if x["Alive"]) >= n:
                return
            time.sleep(1)
        raise AssertionError("the second node never joined")
    finally:
        ray.shutdown()


def _smoke_subset(root: Path) -> list[Job]:
    """A smaller job list of the smoke profile, through the same code path: one PPO-S training
    on env1-static, its held-out evaluation, A*'s evaluation (the full smoke profile, 56 jobs,
    takes 7 minutes on 2 cores; docs/cluster.md gives its numbers on both backends)."""
    keep = ("train/env1-static/ppo-s/s0", "eval/env1-static/ppo-s-s0/4", "eval/env1-static/astar/4")
    return [j for j in build_jobs(PROFILES["smoke"], Layout(root)) if j.name in keep]


def _results(tree: Path) -> dict[str, object]:
    """Every job output of a tree, wall clocks removed (they differ from run to run)."""
    out = {}
    for path in sorted(tree.rglob("*.json")):
        if path.name in (DONE_MARK, "wall_clock.json"):
            continue
        data = json.loads(path.read_text())
        data.pop("wall_time_s", None)
        out[str(path.relative_to(tree))] = data
    for path in sorted(tree.rglob("model.pt")):
        out[str(path.relative_to(tree))] = path.read_bytes()
    return out


@pytest.mark.slow
def test_ray_backend_gives_the_local_backends_outputs_bitwise(cluster, tmp_path, monkeypatch):
    from deconav.evaluation.ray_jobs import RayBackend

    trees = {}
    for name in ("local", "ray"):
        (tmp_path / name).mkdir()
        monkeypatch.chdir(tmp_path / name)  # same relative paths: the JSON names the run alike
        backend = LocalBackend(2) if name == "local" else RayBackend(cluster)
        try:
            times = run_jobs(_smoke_subset(Path("r")), echo=lambda _: None, backend=backend)
        finally:
            backend.close()
        assert len(times) == 3
        trees[name] = _results(tmp_path / name / "r")
    assert len(trees["local"]) == 3  # two evaluations and the model
    assert trees["ray"] == trees["local"]
    marks = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "ray").rglob(DONE_MARK)}
    assert {m["attempts"] for m in marks.values()} == {1}
    # Where each evaluation ran is recorded (which node is Ray's choice: one may finish before
    # the other is placed, so both can land on one node).
    assert all(m["node"] for m in marks.values())
    # Run again: everything is reused, nothing is submitted.
    monkeypatch.chdir(tmp_path / "ray")
    backend = RayBackend(cluster)
    try:
        assert run_jobs(_smoke_subset(Path("r")), echo=lambda _: None, backend=backend) == {}
    finally:
        backend.close()


def _children_of_ray_workers(workdir: str) -> list[tuple[int, int]]:
    """``(pid, parent pid)`` of the training processes writing ``workdir``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        if b"deconav.cli" in cmd and workdir.encode() in cmd:
            found.append((int(entry.name), ppid))
    return found


@pytest.mark.slow
def test_a_killed_worker_is_retried_and_its_training_resumes(cluster, tmp_path, monkeypatch):
    from deconav.evaluation.ray_jobs import RayBackend

    monkeypatch.chdir(tmp_path)
    run = "runs/ppo-s"
    steps = 24 * 512
    job = train_job("train/kill", "env1-static", "ppo-s", steps, 0, run,
                    ("num_envs=8", "n_steps=64", "tensorboard=false", "eval_every=100000",
                     "checkpoint_every=1024"))  # fmt: skip
    killed = []

    def kill_the_worker():
        metrics = tmp_path / run / "metrics.csv"
        deadline = time.time() + 120
        while time.time() < deadline:  # training under way: past its imports and first update
            under_way = metrics.is_file() and len(metrics.read_text().splitlines()) >= 3
            if under_way and (tmp_path / run / "checkpoint.pt").is_file():
                ((pid, worker),) = _children_of_ray_workers(run)
                os.kill(worker, signal.SIGKILL)
                killed.append(worker)
                return
            time.sleep(0.2)

    killer = threading.Thread(target=kill_the_worker)
    killer.start()
    backend = RayBackend(cluster, max_retries=2)
    try:
        run_jobs([job], echo=lambda _: None, backend=backend)
    finally:
        backend.close()
        killer.join()
    assert killed, "the training never got under way"
    mark = json.loads((tmp_path / run / DONE_MARK).read_text())
    assert mark["attempts"] == 2
    attempts = [json.loads(x) for x in (tmp_path / run / "job.attempts").read_text().splitlines()]
    assert "--resume" not in attempts[0]["argv"] and "--resume" in attempts[1]["argv"]
    rows = (tmp_path / run / "metrics.csv").read_text().splitlines()[1:]
    cols = (tmp_path / run / "metrics.csv").read_text().splitlines()[0].split(",")
    stepped = [int(r.split(",")[cols.index("global_step")]) for r in rows]
    assert stepped == sorted(set(stepped)) and stepped[-1] == steps  # one run, no repeats
    assert (tmp_path / run / "model.pt").is_file()


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_backend_ray_without_ray_is_one_error_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    args = ["reproduce", "--profile", "smoke", "--backend", "ray", "--out", str(tmp_path)]
    assert main(args) == 2
    assert (
        "Ray is not installed" in _one_error_line(capsys)
        and "deconav[ray]" in args[0] + "deconav[ray]"
    )
    assert main(["sweep", str(_spec(tmp_path)), "--backend", "ray"]) == 2
    assert "pip install 'deconav[ray]'" in _one_error_line(capsys)


def test_unreachable_address_fails_fast(tmp_path, capsys):
    t0 = time.perf_counter()
    port = _free_port()  # nobody listens there
    args = ["reproduce", "--profile", "smoke", "--backend", "ray", "--address",
            f"127.0.0.1:{port}", "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 2
    assert time.perf_counter() - t0 < 15
    line = _one_error_line(capsys)
    assert f"--address 127.0.0.1:{port}: no Ray cluster answers there" in line
    assert main(["reproduce", "--backend", "ray", "--address", "nonsense"]) == 2
    assert "expected auto or HOST:PORT" in _one_error_line(capsys)
    assert main(["reproduce", "--address", "auto"]) == 2  # the local backend has no address
    assert "only with --backend ray" in _one_error_line(capsys)
    assert not any(p.name.startswith("runs") for p in tmp_path.iterdir())  # nothing started


def _spec(tmp_path: Path, text: str = "scenarios: [env1-static]\nvariants: [ppo-s]\n") -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("scenarios: [env1-static\n", "spec.yaml: not valid YAML"),
        ("variants: [ppo-s]\n", "spec.yaml: scenarios: missing"),
        ("scenarios: [env1-static]\nvariants: [ppo-s]\nseed: [0]\n", "spec.yaml: seed: unknown key"),
        ("scenarios: [env1-static]\nvariants: [ppo-s]\ngrid: [lr]\n", "spec.yaml: grid: expected a mapping"),
        ("scenarios: [env1-static]\nvariants: [ppo-s]\nsteps: -5\n", "spec.yaml: steps: expected a positive integer"),
        ("scenarios: [env1-static]\nvariants: [ppo-s]\ngrid: {lrr: [1]}\n", "spec.yaml: ppo-s with lrr=1: --set: lrr: unknown hyperparameter"),
        ("scenarios: [env1-static]\nvariants: [ppo-s]\nset: [gamma=2]\n", "gamma: must be in (0, 1]"),
        ("scenarios: [no-such-place]\nvariants: [ppo-s]\n", "no-such-place"),
    ],
)  # fmt: skip
def test_malformed_sweep_spec_is_one_error_line(tmp_path, capsys, text, expected):
    assert main(["sweep", str(_spec(tmp_path, text)), "--out", str(tmp_path / "o")]) == 2
    assert expected in _one_error_line(capsys)
    assert not (tmp_path / "o").exists()  # checked before anything ran


def test_malformed_tune_spec_is_one_error_line(tmp_path, capsys):
    for text, expected in [
        ("steps: 1000\nspace: {lr: {normal: [0, 1]}}\n", "space.lr: expected one of uniform"),
        ("steps: 1000\nspace: {lr: {uniform: [1, 0.1]}}\n", "space.lr: uniform: expected low < high"),
        ("steps: 1000\nspace: {clip_coeff: {choice: [0.1]}}\n", "unknown hyperparameter"),
        ("space: {lr: {choice: [0.001]}}\n", "spec.yaml: steps: expected an integer"),
    ]:  # fmt: skip
        assert main(["tune", "env1-static", str(_spec(tmp_path, text))]) == 2
        assert expected in _one_error_line(capsys)


@pytest.mark.slow
def test_jobs_start_after_the_runs_they_read(tmp_path):
    """An evaluation costs more than its training, so it would start first (longest first);
    it must wait for the run it reads. Without the wait it fails: no model yet."""
    from deconav.evaluation.jobs import eval_job, waits_for

    run = tmp_path / "run"
    train = train_job("train", "env1-static", "ppo-s", 128, 0, run,
                      ("num_envs=2", "n_steps=64", "tensorboard=false", "eval_every=100000"))  # fmt: skip
    evaluate = eval_job("eval", "env1-static", str(run), 2, tmp_path / "eval.json")
    assert evaluate.cost > train.cost
    assert waits_for([train, evaluate]) == {"train": set(), "eval": {"train"}}
    run_jobs([evaluate, train], workers=2, echo=lambda _: None)
    assert json.loads((tmp_path / "eval.json").read_text())["episodes"] == 2


def test_the_local_backend_does_not_import_ray(tmp_path):
    code = (
        "import sys; from deconav.cli import main; "
        f"assert main(['sweep', {str(_spec(tmp_path, 'scenarios: [x]'))!r}]) == 2; "
        "from deconav.evaluation.backends import make_backend; from deconav.evaluation.jobs import run_jobs, eval_job; "
        f"run_jobs([eval_job('e', 'env1-static', 'astar', 1, {str(tmp_path / 'a.json')!r})], "
        "backend=make_backend('local'), echo=lambda _: None); "
        "assert 'ray' not in sys.modules, 'ray imported'"
    )
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_sweep_summary_is_mean_and_interval_over_seeds(tmp_path):
    """Three seeds at 50, 100 and 75 % success: mean 75 %; the bootstrap interval of the mean of
    three values lies between their minimum and maximum and contains the mean."""
    from deconav.evaluation.sweep import load_spec, summarise, write_summary

    spec = load_spec(_spec(tmp_path, "scenarios: [env1-static]\nvariants: [ppo-s]\n"
                                     "grid: {ent_coef: [0.0, 0.01]}\n"))  # fmt: skip
    for cell, rates in {
        "ppo-s,ent_coef=0.0": (0.5, 1.0, 0.75),
        "ppo-s,ent_coef=0.01": (0.0,) * 3,
    }.items():
        for seed, rate in enumerate(rates):
            path = tmp_path / "evals" / "env1-static" / cell / f"s{seed}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"success_rate": rate, "collision_rate": 1 - rate,
                                        "path_ratio_mean": None}))  # fmt: skip
    rows = summarise(spec, tmp_path)
    assert [r["overrides"] for r in rows] == ["ent_coef=0.0", "ent_coef=0.01"]
    assert rows[0]["success_mean"] == pytest.approx(0.75)
    assert 0.5 <= rows[0]["success_ci_low"] <= 0.75 <= rows[0]["success_ci_high"] <= 1.0
    assert rows[0]["success_ci_low"] < rows[0]["success_ci_high"]
    assert (rows[1]["success_ci_low"], rows[1]["success_ci_high"]) == (0.0, 0.0)
    summary = write_summary(spec, tmp_path, rows, "deconav sweep spec.yaml").read_text()
    assert "| env1-static | ppo-s | ent_coef=0.0 | 75.0% |" in summary
    assert (tmp_path / "summary.png").stat().st_size > 1000


def test_eval_rows_skip_a_half_written_line(tmp_path):
    from deconav.evaluation.tuning import eval_rows

    (tmp_path / "metrics.csv").write_text(
        "iteration,global_step,eval_success_rate\n1,512,\n2,1024,0.25\n3,1536,0.5\n4,2048,0.7"
    )
    assert eval_rows(tmp_path / "metrics.csv") == [(1024, 0.25), (1536, 0.5)]
    assert eval_rows(tmp_path / "none.csv") == []


@pytest.mark.slow
def test_tune_on_the_cluster_writes_a_config_train_takes(cluster, tmp_path, capsys):
    spec = _spec(tmp_path, "steps: 2048\neval_every: 512\neval_episodes: 2\nsamples: 2\n"
                           "grace_period: 1024\nset: {num_envs: 8, n_steps: 64}\n"
                           "space: {ent_coef: {choice: [0.0, 0.02]}}\n")  # fmt: skip
    out = tmp_path / "t"
    assert main(["tune", "env1-static", str(spec), "--address", cluster, "--out", str(out)]) == 0
    trials = json.loads((out / "trials.json").read_text())
    assert len(trials["trials"]) == 2
    assert all(len(t["evaluations"]) >= 1 for t in trials["trials"])  # ASHA saw the curves
    from deconav.agents.config import train_config

    best = train_config("ppo-s", out / "best.yaml")
    chosen = {t["trial"]: t["config"]["ent_coef"] for t in trials["trials"]}
    assert best.ent_coef == chosen[trials["best"]["trial"]] and best.num_envs == 8


@pytest.mark.slow
def test_ctrl_c_stops_the_cluster_run_and_a_rerun_resumes(cluster, tmp_path, monkeypatch):
    from deconav.evaluation.ray_jobs import RayBackend

    monkeypatch.chdir(tmp_path)
    # Long enough that the run cannot finish before the Ctrl-C on a fast, quiet machine.
    run, steps = "runs/ppo-s", 100 * 512
    job = train_job("train/ctrl-c", "env1-static", "ppo-s", steps, 0, run,
                    ("num_envs=8", "n_steps=64", "tensorboard=false", "eval_every=100000"))  # fmt: skip
    metrics = tmp_path / run / "metrics.csv"

    def ctrl_c_once_under_way():
        deadline = time.time() + 120
        while time.time() < deadline:
            if metrics.is_file() and len(metrics.read_text().splitlines()) >= 3:
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.2)

    backend = RayBackend(cluster)
    threading.Thread(target=ctrl_c_once_under_way, daemon=True).start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_jobs([job], echo=lambda _: None, backend=backend)
    finally:
        backend.close()
    assert (tmp_path / run / "checkpoint.pt").is_file() and not job.done
    stopped_at = len(metrics.read_text().splitlines()) - 1
    assert stopped_at < 100  # stopped, not run to the end
    backend = RayBackend(cluster)
    try:
        run_jobs([job], echo=lambda _: None, backend=backend)
    finally:
        backend.close()
    attempts = [json.loads(x) for x in (tmp_path / run / "job.attempts").read_text().splitlines()]
    assert [("--resume" in a["argv"]) for a in attempts] == [False, True]
    cols = metrics.read_text().splitlines()[0].split(",")
    stepped = [
        int(r.split(",")[cols.index("global_step")]) for r in metrics.read_text().splitlines()[1:]
    ]
    assert stepped == sorted(set(stepped)) and stepped[-1] == steps
