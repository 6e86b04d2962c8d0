"""The Ray backend of the job runner: each job a Ray task on a cluster.

``RayBackend(address)`` connects to a running cluster (``ray start --head`` on one machine,
``ray start --address HEAD:6379`` on the others; ``docs/cluster.md``), or starts a Ray on this
machine when ``address`` is None. Every job becomes one task that reserves the job's CPUs
(``num_cpus``), runs the job's ordinary ``deconav`` command in a subprocess with numba's, torch's
and the BLAS thread pools sized to them, and returns its exit status and standard output
through the object store; the driver writes the ``--json`` results and the ``job.json`` marks.

Files: the jobs write their run directories themselves, so the output directory must be on a
filesystem every node mounts at the same path (NFS, a cloud file share; one machine trivially).
An evaluation reads the run its training job wrote, and a retried or resumed training job needs
the checkpoint its last attempt left, so shipping directories through the object store would
not spare the shared filesystem; each node is checked before any job starts.

Failures: a task whose worker process dies (killed, out of memory, node lost) is retried
(``max_retries``) on any node; its training subprocess gets SIGTERM when the worker dies, saves
a checkpoint and exits, and the retry waits for it (a lock in the run directory) and resumes
from that checkpoint. A job that exits non-zero is not retried: it is an error, as locally.
Ctrl-C (or SIGTERM) on the driver cancels the tasks; a running one passes Ctrl-C on to its job,
whose training checkpoints, so the next run resumes.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import deconav
from deconav.errors import DecoNavError
from deconav.evaluation.jobs import Job, failure, ready, threaded_env

PROBE = ".deconav-ray-probe"
"""A file the driver writes in the output root; every node must read it back (shared files)."""


def import_ray():
    """The ``ray`` module, or a DecoNavError saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise DecoNavError(
            f"--backend ray: Ray is not installed ({exc}); pip install 'deconav[ray]'"
        ) from None
    return ray


def code_path() -> str:
    """The ``PYTHONPATH`` that makes a worker import this very deconav (a checkout or a
    pinned worktree on the shared filesystem), ahead of whatever the node has installed."""
    here = str(Path(deconav.__file__).resolve().parents[1])
    rest = os.environ.get("PYTHONPATH", "")
    return os.pathsep.join([here, *[p for p in rest.split(os.pathsep) if p and p != here]])


def connect(address: str | None, num_cpus: int | None = None):
    """Connect to the Ray cluster at ``address`` (``auto``, ``HOST:PORT``, ``ray://HOST:PORT``)
    or, for None, start one on this machine with ``num_cpus`` CPUs. Returns the ``ray`` module.

    A ``HOST:PORT`` nobody listens on fails within seconds (Ray itself would retry for a
    minute): one error line naming the address."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    if address not in (None, "auto") and not address.startswith("ray://"):
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit():
            raise DecoNavError(f"--address {address}: expected auto or HOST:PORT")
        try:
            socket.create_connection((host, int(port)), timeout=5).close()
        except OSError as exc:
            raise DecoNavError(
                f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); "
                "start one with `ray start --head` (docs/cluster.md)"
            ) from None
    options = {"runtime_env": {"env_vars": {"PYTHONPATH": code_path()}},
               "log_to_driver": False, "logging_level": "warning"}  # fmt: skip
    if address is None:
        options.update(num_cpus=num_cpus, include_dashboard=False)
    try:
        ray.init(address=address, **options)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DecoNavError(f"--address {address}: cannot connect to Ray ({first})") from None
    return ray


def die_with_parent(sig: int = signal.SIGTERM):
    """A ``preexec_fn`` that has Linux send ``sig`` to the child when the process that started
    it dies: a killed Ray worker must not leave its training running beside the retry."""

    def preexec():
        os.setsid()
        # A Ray worker blocks SIGINT; the mask is inherited, and training must see Ctrl-C.
        signal.pthread_sigmask(signal.SIG_SETMASK, [])
        if sys.platform.startswith("linux"):
            ctypes.CDLL(None).prctl(1, int(sig))  # PR_SET_PDEATHSIG

    return preexec


def run_on_node(job: Job, cwd: str) -> dict:
    """The body of a job's Ray task: run the job's command here, in ``cwd`` (the driver's
    working directory, on the shared filesystem). Returns its exit status, standard output,
    wall clock and where it ran."""
    import fcntl

    workdir = Path(cwd, job.workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    lock = open(workdir / ".job.lock", "w")  # noqa: SIM115 (held by the child too)
    # A killed attempt's training may still be writing its checkpoint: wait for it to exit.
    fcntl.flock(lock, fcntl.LOCK_EX)
    job = dataclasses.replace(job, workdir=str(workdir))
    command = job.command()
    import ray

    node = f"{ray.util.get_node_ip_address()} ({ray.get_runtime_context().get_node_id()[:8]})"
    with open(workdir / "job.attempts", "a") as f:
        f.write(json.dumps({"node": node, "pid": os.getpid(), "argv": command[3:]}) + "\n")
    attempts = len((workdir / "job.attempts").read_text().splitlines())
    env = threaded_env(job.cpus)
    env["PYTHONPATH"] = code_path()
    t0 = time.perf_counter()
    with open(workdir / "job.log", "w") as log, tempfile.TemporaryFile() as out:
        proc = subprocess.Popen(
            command, cwd=cwd, stdout=out if job.stdout_to else log, stderr=log, env=env,
            pass_fds=(lock.fileno(),), preexec_fn=die_with_parent(),
        )  # fmt: skip
        try:
            # Poll, not wait(): ray.cancel raises KeyboardInterrupt only between bytecodes.
            while (rc := proc.poll()) is None:
                time.sleep(0.2)
        except KeyboardInterrupt:  # ray.cancel: let training checkpoint, then stop
            proc.send_signal(signal.SIGINT)
            proc.wait()
            raise
        out.seek(0)
        stdout = out.read()
    lock.close()
    wall = time.perf_counter() - t0
    return {"rc": rc, "stdout": stdout, "wall": wall, "node": node, "attempts": attempts}


def _probe(path: str) -> str | None:
    try:
        return Path(path).read_text()
    except OSError:
        return None


class RayBackend:
    """Runs a job list as Ray tasks (module docstring).

    Args:
        address: the cluster (``auto``, ``HOST:PORT``); None starts Ray on this machine.
        num_cpus: CPUs of the Ray started here when ``address`` is None.
        max_retries: retries of a task whose worker process died.
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 max_retries: int = 3):  # fmt: skip
        self.ray = connect(address, num_cpus)
        self.max_retries = max_retries
        self._started_here = address is None
        self.nodes = [n for n in self.ray.nodes() if n["Alive"] and n["Resources"].get("CPU")]
        self.slots = int(sum(n["Resources"]["CPU"] for n in self.nodes))

    def close(self) -> None:
        """Disconnect (and stop the Ray this backend started)."""
        self.ray.shutdown()

    def check_shared_files(self, root: Path) -> None:
        """Every node must see the files the driver writes under ``root``."""
        ray = self.ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        root.mkdir(parents=True, exist_ok=True)
        token = secrets.token_hex(8)
        (root / PROBE).write_text(token)
        probe = ray.remote(num_cpus=0, max_retries=0)(_probe)
        refs = {
            n["NodeManagerAddress"]: probe.options(
                scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)
            ).remote(str((root / PROBE).resolve()))
            for n in self.nodes
        }
        try:
            seen = dict(zip(refs, ray.get(list(refs.values()), timeout=120), strict=True))
        except ray.exceptions.GetTimeoutError:
            raise DecoNavError("--backend ray: the nodes did not answer within 120 s") from None
        except ray.exceptions.RayError as exc:
            raise DecoNavError(f"--backend ray: a node cannot run deconav ({exc})") from None
        finally:
            (root / PROBE).unlink(missing_ok=True)
        for node, value in seen.items():
            if value != token:
                raise DecoNavError(
                    f"node {node}: does not see {root.resolve()}; the Ray backend needs the "
                    "output directory on a filesystem every node mounts at the same path"
                )

    def run(self, todo, waits_for, finished) -> None:
        ray = self.ray
        if not todo:
            return
        biggest = max(n["Resources"]["CPU"] for n in self.nodes)
        for job in todo:
            if job.cpus > biggest:
                raise DecoNavError(
                    f"{job.name}: needs {job.cpus} CPUs, no node has more than {biggest:g}"
                )
        roots = [str(Path(j.workdir).resolve()) for j in todo]
        self.check_shared_files(Path(os.path.commonpath(roots)))
        task = ray.remote(run_on_node)
        cwd = os.getcwd()
        todo, running, done = list(todo), {}, set()
        try:
            while todo or running:
                for job in ready(todo, waits_for, done):
                    todo.remove(job)
                    ref = task.options(num_cpus=job.cpus, max_retries=self.max_retries,
                                       name=job.name).remote(job, cwd)  # fmt: skip
                    running[ref] = job
                if not running:
                    raise DecoNavError(f"job list: {todo[0].name} waits for a job not in the list")
                finished_refs, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
                for ref in finished_refs:
                    job = running.pop(ref)
                    self._collect(job, ref, finished)
                    done.add(job.name)
        except (KeyboardInterrupt, DecoNavError):
            self._stop(list(running))
            raise

    def _collect(self, job: Job, ref, finished) -> None:
        ray = self.ray
        try:
            result = ray.get(ref)
        except ray.exceptions.RayError as exc:
            first = str(exc).strip().splitlines()[0]
            raise DecoNavError(f"{job.name}: its Ray task failed ({first})") from None
        if result["rc"] != 0:
            raise failure(job, result["rc"])
        if job.stdout_to:
            Path(job.stdout_to).parent.mkdir(parents=True, exist_ok=True)
            Path(job.stdout_to).write_bytes(result["stdout"])
        finished(job, result["wall"], node=result["node"], attempts=result["attempts"])

    def _stop(self, refs) -> None:
        """Cancel the submitted tasks (a running one passes Ctrl-C on to its job: training
        checkpoints) and wait for them to end."""
        for ref in refs:
            self.ray.cancel(ref)
        if refs:
            self.ray.wait(refs, num_returns=len(refs), timeout=300)
