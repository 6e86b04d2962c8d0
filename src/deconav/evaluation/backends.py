"""The job backends by name, for the command line: ``local`` (processes on this machine, the
default, no Ray needed) or ``ray`` (:mod:`deconav.evaluation.ray_jobs`, imported only when asked
for). Its own module so that :mod:`~deconav.evaluation.jobs` never imports the Ray backend, which
builds on it."""

from __future__ import annotations

from deconav.errors import DecoNavError
from deconav.evaluation.jobs import BACKENDS, Backend, LocalBackend


def make_backend(name: str, workers: int = 2, address: str | None = None) -> Backend:
    """The backend called ``name``: ``local`` (``workers`` processes here) or ``ray`` (tasks on
    the Ray cluster at ``address``: ``auto``, ``HOST:PORT``, or None for a Ray started on this
    machine with ``workers`` CPUs). Connecting happens here, so a bad address fails at once."""
    if name == "local":
        if address is not None:
            raise DecoNavError("--address: only with --backend ray")
        return LocalBackend(workers)
    if name == "ray":
        from deconav.evaluation.ray_jobs import RayBackend

        return RayBackend(address=address, num_cpus=workers)
    raise DecoNavError(f"--backend {name}: unknown; use one of {', '.join(BACKENDS)}")
