"""Where independent jobs run: local processes (the default; needs no Ray) or Ray tasks.

    engine = Engine("ray", workers=2)                 # a local Ray instance of 2 CPUs
    engine = Engine("ray", address="auto")            # an existing cluster (``ray start --head``)
    for index, out in run(work, jobs, engine, setup=BitePlanner, desc="plans"):
        ...                                           # as they finish; out is a Lost when it failed

``work(context, *job)`` is a module-level function; ``context`` is what ``setup()`` made in the
process that runs it (one per process, reused for all its jobs: a BitePlanner holds a pybullet
client), None without a setup.  Either engine gives the same results for the same jobs: the jobs
carry their own seeds, and nothing depends on which process ran them.

* ``local``: ``workers`` <= 1 runs in this process; otherwise a spawn-context process pool, one
  BLAS/OpenMP thread per worker (WORKER_THREADS).  Ctrl-C stops the pool.
* ``ray``: each job is one Ray task (1 CPU).  A task whose worker process died, or which raised,
  runs again up to ``retries`` times (Ray's ``max_retries``, ``retry_exceptions``); a job that
  still fails comes back as a :class:`Lost` with the reason, never silently dropped.  Without
  ``address`` a local instance of ``workers`` CPUs is started on 127.0.0.1 (no dashboard) and
  shut down afterwards.  Ray listens on every interface and probes a public DNS address to find
  its own: on a machine whose traffic must stay local run it inside a loopback-only network
  namespace (README, "Scale-out on Ray").  On a cluster every node needs this workspace
  installed (or a ``runtime_env``), as the tasks import it.

Progress is a tqdm bar on stderr; KeyboardInterrupt ends ``run`` early (the caller marks the
results interrupted: :func:`run` sets ``Progress.interrupted``).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass

ENGINES = ("local", "ray")
WORKER_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
MAX_WORKERS = 4096


@dataclass(frozen=True)
class Engine:
    """name ``local`` or ``ray``; ``workers``: local processes, or the CPUs of a Ray instance
    started here (ignored with ``address``); ``address``: an existing Ray cluster ("auto",
    "HOST:PORT", "ray://HOST:10001"); ``retries``: Ray re-runs of a failed task."""

    name: str = "local"
    workers: int = 1
    address: str | None = None
    retries: int = 1

    def __post_init__(self):
        if self.name not in ENGINES:
            raise ValueError(f"engine: must be one of {', '.join(ENGINES)}, got {self.name!r}")
        if isinstance(self.workers, bool) or int(self.workers) != self.workers or \
                not 1 <= self.workers <= MAX_WORKERS:
            raise ValueError(f"workers: must be an integer in [1, {MAX_WORKERS}], got {self.workers!r}")
        if isinstance(self.retries, bool) or int(self.retries) != self.retries or not 0 <= self.retries <= 10:
            raise ValueError(f"retries: must be an integer in [0, 10], got {self.retries!r}")
        if self.address is not None and self.name != "ray":
            raise ValueError("address: only for the ray engine")
        if self.address is not None and not str(self.address).strip():
            raise ValueError("address: empty")

    def to_dict(self) -> dict:
        return {"engine": self.name, "workers": self.workers, "address": self.address, "retries": self.retries}


@dataclass(frozen=True)
class Lost:
    """A job that did not come back: its worker died or it raised, ``attempts`` times."""

    message: str
    attempts: int


@dataclass
class Progress:
    """What :func:`run` did: ``done`` jobs, ``lost`` of them as Lost, ``interrupted`` by Ctrl-C."""

    done: int = 0
    lost: int = 0
    interrupted: bool = False


_CONTEXT: dict = {}


def _context(setup):
    """This process's context for ``setup`` (made once)."""
    if setup is None:
        return None
    if setup not in _CONTEXT:
        _CONTEXT[setup] = setup()
    return _CONTEXT[setup]


def _init_local_worker(setup) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    _context(setup)


def _call(item):
    work, setup, job = item
    return work(_context(setup), *job)


def _indexed_call(item):
    index, work, setup, job = item
    return index, work(_context(setup), *job)


def run(work: Callable, jobs: list, engine: Engine | None = None, *, setup: Callable | None = None,
        desc: str = "jobs", unit: str = "job", progress: bool = True,
        state: Progress | None = None) -> Iterator[tuple[int, object]]:
    """(index into ``jobs``, ``work(context, *job)`` or a :class:`Lost`) for every job, in the order
    they finish; ``state`` (a Progress) counts them and says whether Ctrl-C ended the run."""
    from tqdm import tqdm

    engine = engine or Engine()
    state = state if state is not None else Progress()
    bar = tqdm(total=len(jobs), desc=desc, unit=unit, file=sys.stderr, disable=not progress, dynamic_ncols=True)
    try:
        gen = _ray(work, jobs, engine, setup) if engine.name == "ray" else _local(work, jobs, engine, setup)
        try:
            for index, out in gen:
                state.done += 1
                state.lost += isinstance(out, Lost)
                bar.update(1)
                yield index, out
        except KeyboardInterrupt:
            state.interrupted = True
        finally:
            gen.close()
    finally:
        bar.close()


def _local(work, jobs, engine: Engine, setup) -> Iterator[tuple[int, object]]:
    if engine.workers <= 1 or len(jobs) <= 1:
        context = setup() if setup is not None else None
        try:
            for i, job in enumerate(jobs):
                yield i, work(context, *job)
        finally:
            if hasattr(context, "close"):
                context.close()
        return
    ctx = mp.get_context("spawn")
    # One BLAS/OpenMP thread per worker: the workers fill the cores, and idle BLAS threads
    # spinning beside another worker made the learned sampler's small matmuls 8x slower.
    saved = {k: os.environ.get(k) for k in WORKER_THREADS}
    os.environ.update(WORKER_THREADS)
    try:
        pool = ctx.Pool(min(engine.workers, len(jobs)), initializer=_init_local_worker, initargs=(setup,))
    finally:
        _restore(saved)
    try:
        yield from pool.imap_unordered(_indexed_call, [(i, work, setup, job) for i, job in enumerate(jobs)],
                                       chunksize=1)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _restore(saved: dict) -> None:
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def ray_init(engine: Engine) -> bool:
    """Connect to ``engine.address`` or start a local instance; whether this call started it."""
    import ray

    if ray.is_initialized():
        return False
    if engine.address:
        ray.init(address=engine.address, log_to_driver=False)
        return True
    saved = {k: os.environ.get(k) for k in WORKER_THREADS}
    os.environ.update(WORKER_THREADS)  # (the raylet's workers inherit this process's environment)
    os.environ.setdefault("RAY_NODE_IP_ADDRESS", "127.0.0.1")
    try:
        ray.init(num_cpus=engine.workers, _node_ip_address="127.0.0.1", include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    finally:
        _restore(saved)
    return True


def _ray(work, jobs, engine: Engine, setup) -> Iterator[tuple[int, object]]:
    import ray
    from ray import exceptions as rex

    started = ray_init(engine)
    task = ray.remote(num_cpus=1, max_retries=engine.retries, retry_exceptions=engine.retries > 0)(_call)
    pending: list = []
    try:
        refs = {task.remote((work, setup, job)): i for i, job in enumerate(jobs)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=None)
            for ref in done:
                try:
                    out = ray.get(ref)
                except (rex.RayTaskError, rex.WorkerCrashedError, rex.RayActorError, rex.ObjectLostError,
                        rex.NodeDiedError, rex.TaskUnschedulableError, rex.LocalRayletDiedError) as exc:
                    lines = str(exc).strip().splitlines()
                    out = Lost(f"{type(exc).__name__}: {lines[-1] if lines else ''}"[:500], engine.retries + 1)
                yield refs[ref], out
    finally:
        for ref in pending:  # (Ctrl-C or an error: what has not run yet does not run)
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
