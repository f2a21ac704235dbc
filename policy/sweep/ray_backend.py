"""Jobs as Ray tasks: a local Ray sized to the machine, or an existing cluster joined at ``--address``.

The local Ray gets one CPU per usable core (or ``--workers``), no dashboard and a small
object store (``OBJECT_STORE_BYTES``: the tasks return only short briefs, their results are
files), kept in /dev/shm when that has room and on disk (the temporary folder) when it does
not, so a container with Docker's 64 MiB /dev/shm runs as well. Every task asks for one CPU.
Workers import grindcell from the same source tree as the driver (``PYTHONPATH``: inherited
from the command by the local Ray, in the job's runtime environment on a cluster); job
functions of modules outside it (tests, bench scripts) are shipped by value. A task whose
worker or node dies is retried by Ray (``max_retries``); an error raised by the job itself is
not retried: the sweep stops and names the job.

Ray's servers listen on every interface of the machine (Ray has no setting that binds them
to loopback); Ray 2.60's token authentication refuses peers without the cluster's token.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path

from models.errors import GrindcellError, SweepError
from policy.sweep.job import Job, execute

OBJECT_STORE_BYTES = 256 * 2**20
"""Object store of the local Ray [bytes] (Ray's floor is 75 MiB)."""
SHM = Path("/dev/shm")
CANCEL_GRACE_S = 30.0
"""How long running jobs get to stop at a clean point after Ctrl-C or a failed job [s]."""
SOURCE_ROOT = Path(__file__).resolve().parents[2]
"""The folder holding grindcell's packages."""
PACKAGES = ("models", "controllers", "policy", "cell")
"""grindcell's packages, which workers import from ``SOURCE_ROOT``."""


def ray_available() -> bool:
    """Whether Ray is installed (the ``[cluster]`` extra)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def usable_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_ray_settings(workers: int | None, shm_free_bytes: int | None = None) -> tuple[dict, str]:
    """``ray.init`` keywords of the local Ray and a line that says how it is set up.

    Args:
        workers: Parallel tasks (CPUs given to Ray); the usable cores if None.
        shm_free_bytes: Free bytes in /dev/shm; measured if None.

    Returns:
        (keywords, description).
    """
    cpus = workers or usable_cpus()
    if shm_free_bytes is None:
        shm_free_bytes = shutil.disk_usage(SHM).free if SHM.is_dir() else 0
    kw = {"num_cpus": cpus, "object_store_memory": OBJECT_STORE_BYTES, "include_dashboard": False}
    store = f"{OBJECT_STORE_BYTES // 2**20} MiB object store"
    if shm_free_bytes < 1.25 * OBJECT_STORE_BYTES:  # room for Ray's own headroom as well
        kw["_plasma_directory"] = tempfile.gettempdir()
        store += f" on disk in {kw['_plasma_directory']} (/dev/shm has {shm_free_bytes // 2**20} MiB free)"
    else:
        store += " in /dev/shm"
    return kw, f"a local Ray with {cpus} worker{'s' if cpus > 1 else ''} (1 CPU per job, {store})"


def _worker_env() -> dict[str, str]:
    """What every worker's environment must hold: grindcell's source tree first, one BLAS thread."""
    path = os.pathsep.join(p for p in (str(SOURCE_ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {"PYTHONPATH": path, "OMP_NUM_THREADS": "1"}


@contextmanager
def _inherited(env: dict[str, str]):
    """``env`` in this process's environment while the local Ray starts, as it was afterwards.

    The local Ray's servers are this process's children and its workers theirs, so they inherit
    it. That keeps the workers Ray starts with the node (before the first task) usable: a
    runtime environment would make Ray start fresh workers for the first tasks instead.
    """
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _ship_job_modules(ray, jobs: Sequence[Job]) -> None:
    """Job functions outside grindcell's packages travel by value (workers cannot import tests or bench scripts)."""
    for job in jobs:
        module = sys.modules.get(job.fn.__module__)
        if module is None or module.__name__ == "__main__" or module.__name__.split(".")[0] in PACKAGES:
            continue
        ray.cloudpickle.register_pickle_by_value(module)


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """SweepError unless something accepts TCP connections at ``address`` (Ray itself would retry for minutes)."""
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise SweepError(
            f"no Ray head answers at --address {address}: {why}; start one with `ray start --head`"
        ) from None


def connect(address: str | None, workers: int | None) -> tuple[object, bool, str, float]:
    """Start the local Ray, or join the cluster at ``address``.

    Returns:
        (the ray module, whether this call started the connection, description, start-up time [s]).
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    if ray.is_initialized():
        return ray, False, "the Ray this process has joined", 0.0
    if address is not None:
        check_reachable(address)
    old_term = signal.getsignal(signal.SIGTERM)  # ray.init installs its own SIGTERM handler
    t0 = time.perf_counter()
    common = {"log_to_driver": False, "logging_level": logging.WARNING}
    try:
        if address is not None:  # the cluster's workers get the environment through the job's runtime env
            ray.init(address=address, runtime_env={"env_vars": _worker_env()}, **common)
            cpus = int(ray.cluster_resources().get("CPU", 0))
            what = f"the Ray cluster at {address} ({cpus} CPUs on {len(ray.nodes())} nodes)"
        else:
            kw, what = local_ray_settings(workers)
            with _inherited(_worker_env()):
                ray.init(**kw, **common)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        if ray.is_initialized():
            ray.shutdown()
        hint = "; a cluster with token authentication needs RAY_AUTH_MODE=token here" if address else ""
        raise SweepError(f"cannot start Ray{f' at {address}' if address else ''}: {exc}{hint}") from None
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    return ray, True, what, time.perf_counter() - t0


def run_on_ray(
    ray,
    jobs: Sequence[Job],
    root: Path,
    done: Callable[[Job, dict], None],
    retries: int = 3,
    tick: Callable[[], None] | None = None,
) -> None:
    """Run ``jobs`` as Ray tasks; call ``done(job, brief)`` as each one ends.

    Args:
        ray: The connected ray module.
        jobs: Jobs to run.
        root: The sweep's root folder.
        done: Called in the driver when a job has written its result.
        retries: Retries of a task whose worker or node died.
        tick: Called in the driver about once a second while jobs run (the bar's look at them).

    Raises:
        SweepError: A job failed (named), or died more than ``retries`` times.
        KeyboardInterrupt: Ctrl-C or SIGTERM; running jobs were asked to stop at a clean point.
    """
    from ray.exceptions import RayTaskError, TaskCancelledError

    _ship_job_modules(ray, jobs)
    task = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(execute)
    refs = {task.remote(job, str(root)): job for job in jobs}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
            if tick is not None:
                tick()
            for ref in ready:
                job = refs.pop(ref)
                try:
                    brief = ray.get(ref)
                except RayTaskError as exc:
                    cause = exc.cause if isinstance(exc.cause, BaseException) else exc
                    if isinstance(cause, GrindcellError):
                        raise SweepError(f"job {job.name} failed: {cause}") from None
                    raise SweepError(f"job {job.name} failed:\n{exc}") from None
                except TaskCancelledError:
                    continue
                except ray.exceptions.RayError as exc:  # worker or node died more often than retried
                    raise SweepError(f"job {job.name} did not finish after {retries} retries: {exc}") from None
                done(job, brief)
    except BaseException:
        _stop(ray, list(refs))
        raise


def _stop(ray, refs: list) -> None:
    """Ask running tasks to stop (a KeyboardInterrupt in each, which the learners turn into a checkpoint)."""
    for ref in refs:
        try:
            ray.cancel(ref, force=False)
        except Exception:  # already finished or its worker gone
            pass
    deadline = time.monotonic() + CANCEL_GRACE_S
    while refs and time.monotonic() < deadline:
        _, refs = ray.wait(refs, num_returns=len(refs), timeout=1.0)
    for ref in refs:
        try:
            ray.cancel(ref, force=True)
        except Exception:
            pass


__all__ = ["OBJECT_STORE_BYTES", "connect", "local_ray_settings", "ray_available", "run_on_ray", "usable_cpus"]
