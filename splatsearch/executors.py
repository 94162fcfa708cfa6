"""Where a run's jobs execute: ``--executor local`` (this process, or a pool of spawned
processes) or ``--executor ray`` (a local Ray, or a running cluster with ``--ray-address auto``).

A job is one home (harvest) or one episode (navigation). :meth:`Executor.imap_unordered` yields each job's
result as it finishes, in whatever order; a job that raises, or whose Ray worker dies on every one of its
``max_retries`` retries, yields a :class:`Failure` instead, so the caller records it and the run goes on.
The callers write every output file themselves, in this process, so the files are the same whichever
executor ran the jobs (on a cluster, the output folder must be on a shared file system).
"""

from __future__ import annotations

import argparse
import signal
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from .errors import UserError

EXECUTORS = ("local", "ray")
RAY_INSTALL = "pip install -e '.[ray]' (or pip install 'ray[default]>=2.9')"


@dataclass(frozen=True)
class Failure:
    """A job that did not finish: its error, and the traceback where there is one."""

    job: Any
    error: str
    traceback: str = ""


@dataclass(frozen=True)
class Executor:
    kind: str = "local"
    num_workers: int = 1              # local: processes; ray, started here: the local Ray's CPUs
    ray_address: str | None = None    # None: start a local Ray; "auto" or host:port: join that cluster
    max_retries: int = 3              # Ray retries a task whose worker died this many times

    def __post_init__(self):
        if self.kind not in EXECUTORS:
            raise UserError(f"--executor must be one of {EXECUTORS}, got {self.kind!r}")
        if self.kind == "ray":
            try:
                import ray  # noqa: F401
            except ImportError:
                raise UserError(f"--executor ray needs Ray, which is not installed: {RAY_INSTALL}") from None

    def imap_unordered(self, fn: Callable[[Any], Any], jobs: Iterable) -> Iterator[Any]:
        """``fn(job)`` for every job (``fn`` must be picklable where it runs elsewhere), yielded as each
        finishes; a :class:`Failure` for a job that raised or was lost."""
        jobs = list(jobs)
        guarded = _Guarded(fn)
        if self.kind == "ray":
            yield from _ray_imap(guarded, jobs, self.ray_address, self.num_workers, self.max_retries)
        elif self.num_workers > 1 and len(jobs) > 1:
            with spawn_pool(min(self.num_workers, len(jobs))) as pool:
                yield from pool.imap_unordered(guarded, jobs)
        else:
            yield from map(guarded, jobs)


LOCAL = Executor()  # this process: the default of every caller


class _Guarded:
    """``fn``, with an exception turned into a :class:`Failure` (a picklable callable, unlike a closure)."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def __call__(self, job):
        try:
            return self.fn(job)
        except Exception as e:
            return Failure(job, f"{type(e).__name__}: {e}", traceback.format_exc(limit=5))


def _ray_imap(fn: _Guarded, jobs: list, address: str | None, num_cpus: int, max_retries: int) -> Iterator[Any]:
    """One Ray task per job (1 CPU each; a task whose worker dies is retried ``max_retries`` times)."""
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(address=address, num_cpus=num_cpus if address is None else None, include_dashboard=False,
                 configure_logging=False, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=max_retries)(_call)
    fn_ref = ray.put(fn)
    pending = {task.remote(fn_ref, job): job for job in jobs}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(done[0])
            try:
                yield ray.get(done[0])
            except ray.exceptions.RayError as e:  # the worker died on every attempt, or the node was lost
                yield Failure(job, f"{type(e).__name__} after {max_retries} retries: {str(e).splitlines()[0]}")
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def _call(fn: _Guarded, job):
    return fn(job)


def spawn_pool(processes: int):
    """A spawn-context ``multiprocessing.Pool`` (each worker gets its own EGL context) whose workers ignore
    Ctrl-C: this thread blocks SIGINT while it starts them, and they keep that mask for life, so only the main
    process gets the KeyboardInterrupt, and leaving the pool's ``with`` block stops them without a traceback
    each. A Ctrl-C while the pool starts is held, not lost: another thread of this process (torch's, tqdm's)
    can take the signal while this one blocks it, and its KeyboardInterrupt then broke the start half-way
    (the workers died on a half-sent start-up, each with a traceback). So, in the main thread, a handler
    that only records it stands in meanwhile, and a recorded Ctrl-C is raised again, to the handler that was
    there before, once the pool is up (the pool is stopped if that raises). The resource tracker starts
    first, as its launch unblocks SIGINT."""
    import multiprocessing as mp
    import threading
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    caught: list[int] = []
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda sig, frame: caught.append(sig)) if main else None
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        pool = mp.get_context("spawn").Pool(processes)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # one blocked till now arrives: recorded
        if main:
            signal.signal(signal.SIGINT, previous)
    if caught:
        try:
            signal.raise_signal(signal.SIGINT)
        except BaseException:
            pool.terminate()
            raise
    return pool


def add_executor_args(parser: argparse.ArgumentParser, unit: str) -> None:
    """``--num-workers``, ``--executor`` and ``--ray-address``, for jobs that are one ``unit`` each."""
    from .cli import positive_int

    parser.add_argument("--num-workers", type=positive_int, default=1,
                        help=f"{unit}s run in parallel: local processes, or the CPUs of a Ray started here")
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help=f"where the {unit}s run: local (this machine's processes) or ray (one Ray task per "
                             f"{unit}; needs {RAY_INSTALL}) (default: %(default)s)")
    parser.add_argument("--ray-address", default=None,
                        help="with --executor ray: a running cluster to join (auto, or host:port); default: start "
                             "a local Ray with --num-workers CPUs")


def executor_from_args(args: argparse.Namespace) -> Executor:
    if args.ray_address is not None and args.executor != "ray":
        raise UserError("--ray-address needs --executor ray")
    return Executor(args.executor, args.num_workers, args.ray_address)
