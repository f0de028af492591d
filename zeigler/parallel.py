"""Serial, multi-process and dask.distributed evaluation behind one Executor.

This module knows nothing of rules or robots: it maps a picklable function over
batches of work and returns the results in batch order. Typical use::

    from zeigler.parallel import batch_ranges, make_executor

    batches = batch_ranges(len(problems), batch_size=8)      # fixed, worker-independent
    with make_executor(workers=args.workers, scheduler=args.scheduler) as pool:
        for generation in range(n_generations):
            per_batch = pool.map_batches(evaluate_batch, [(ruleset, problems[r]) for r in batches])
            results = [x for batch in per_batch for x in batch]

API:

- :func:`make_executor` ``(workers=1, scheduler=None, *, threads=False,
  connect_timeout=5.0, preload=()) -> WorkerPool``: ``workers == 1`` and no scheduler:
  serial, in this process; ``workers > 1``: that many local processes, or with ``threads``
  that many threads of this process (for functions that release the GIL, such as a numba
  kernel compiled ``nogil``); ``scheduler="local"``: a dask
  ``LocalCluster`` (``workers`` processes, 2 when ``workers`` is 1) started here and stopped
  on exit; ``scheduler="tcp://HOST:PORT"``: an existing dask cluster (``workers`` is then
  ignored). An unreachable scheduler, a bad address or a missing dask install is a
  :class:`ZeiglerError` raised at once.
- :class:`WorkerPool`: a ``concurrent.futures.Executor`` and context manager. Use
  :meth:`WorkerPool.map_batches`; ``submit`` also works. ``executor`` is the pool underneath,
  :meth:`WorkerPool.restart` replaces it (done for you after a worker dies).
- :func:`map_batches` ``(executor, fn, batches, *, retries=3) -> list``: one task per
  batch, results in batch order whatever the completion order; batches lost to a dead
  worker are re-run (only those), a batch lost more than ``retries`` times is a
  ``ZeiglerError``. Exceptions raised by ``fn`` itself propagate unchanged and are not
  retried. Works with a :class:`WorkerPool` (which can rebuild a broken process pool) or
  any other ``Executor``.
- :func:`prepare_workers` ``(preload)``: start the local workers' fork server early, so it
  imports ``preload`` (a warm-up module) while the caller sets its run up.
- :func:`batch_ranges` ``(n_items, batch_size) -> list[range]``: batch boundaries that
  depend only on the number of items, never on the workers.

Determinism: results are byte-identical whatever the executor and the worker count as long
as (a) the batches are fixed (:func:`batch_ranges`), (b) every random number a task uses
comes from seeds derived per *item* from the run's ``SeedSequence`` (e.g.
``seq.spawn(n_items)``, then item ``i`` uses child ``i``), shipped inside the batch, and
(c) ``fn`` is a pure function of its batch. Nothing here draws random numbers.

``fn`` and each batch are pickled for every task: make ``fn`` a module-level function or a
``functools.partial`` of one (lambdas and closures only work in the serial and dask modes),
and make batches big enough to amortise the per-task overhead (``bench/executor_overhead.py``
measures it; ``docs/scaling.md`` says how to choose).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import multiprocessing.forkserver
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import (
    BrokenExecutor,
    CancelledError,
    Executor,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    as_completed,
)
from typing import TYPE_CHECKING, Any, Literal, ParamSpec, TypeVar

from rulelang.errors import ZeiglerError

if TYPE_CHECKING:
    from types import TracebackType

__all__ = [
    "SerialExecutor",
    "WorkerPool",
    "batch_ranges",
    "limit_malloc_arenas",
    "make_executor",
    "map_batches",
    "prepare_workers",
    "usable_cores",
]

T = TypeVar("T")
R = TypeVar("R")
P = ParamSpec("P")

PoolKind = Literal["serial", "threads", "processes", "dask-local", "dask"]

_log = logging.getLogger(__name__)

#: Environment variables that cap the thread pools of BLAS/OpenMP libraries (numpy's included).
THREAD_LIMIT_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)

#: Workers a ``scheduler="local"`` cluster gets when ``workers`` is left at 1.
DEFAULT_LOCAL_CLUSTER_WORKERS = 2


# ---------------------------------------------------------------------------- batches


def batch_ranges(n_items: int, batch_size: int) -> list[range]:
    """Split ``range(n_items)`` into consecutive ranges of ``batch_size`` (the last may be shorter).

    The boundaries depend on nothing but the two numbers, so the same work is grouped the
    same way whatever the executor or worker count.

    Raises:
        ZeiglerError: ``n_items`` is negative or ``batch_size`` is below 1.
    """
    if n_items < 0:
        raise ZeiglerError(f"number of items must be >= 0, got {n_items}")
    if batch_size < 1:
        raise ZeiglerError(f"batch size must be >= 1, got {batch_size}")
    return [range(lo, min(lo + batch_size, n_items)) for lo in range(0, n_items, batch_size)]


# ---------------------------------------------------------------------------- executors


class SerialExecutor(Executor):
    """An Executor that runs each call in this process, inside ``submit``.

    It returns an already-completed Future, so serial and parallel runs share one code path.
    ``KeyboardInterrupt`` and other non-``Exception`` errors are not captured: they
    propagate from ``submit``.
    """

    def __init__(self) -> None:
        self._shut_down = False

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        if self._shut_down:
            raise RuntimeError("cannot schedule new futures after shutdown")
        future: Future[T] = Future()
        future.set_running_or_notify_cancel()
        try:
            result = fn(*args, **kwargs)
        except Exception as exc:
            future.set_exception(exc)
        else:
            future.set_result(result)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._shut_down = True


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


#: glibc's ``mallopt`` parameter for the number of malloc arenas (``M_ARENA_MAX``).
_M_ARENA_MAX = -8
#: Malloc arenas a process with worker threads keeps (see :func:`limit_malloc_arenas`).
THREAD_ARENAS = 2


def limit_malloc_arenas(n: int = THREAD_ARENAS) -> bool:
    """Let glibc's malloc keep at most ``n`` arenas in this process; True if it took.

    glibc gives each thread that allocates its own arena, up to eight per core, and
    memory freed in one arena is not reused by another, so a run whose learners and jobs
    allocate on several threads holds more memory than a serial one (docs/scaling.md,
    "Per worker"). A ``MALLOC_ARENA_MAX`` set in the environment is the user's and is
    left alone; elsewhere than glibc this does nothing.
    """
    if os.environ.get("MALLOC_ARENA_MAX") or not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_ARENA_MAX, n))


def _limit_worker_threads() -> None:
    """Process-pool initializer: one BLAS/OpenMP thread per worker (workers are the parallelism)."""
    for name in THREAD_LIMIT_VARS:
        os.environ[name] = "1"


def _process_context(preload: Sequence[str] = ()) -> multiprocessing.context.BaseContext:
    """The start method for local workers: ``forkserver`` where available, else ``spawn``.

    ``fork`` is never used: the parent may hold threads (dask's event loop, BLAS pools, the
    executor's own manager thread) and forking a threaded process can deadlock a child.
    The fork server is a single-threaded process started once; forking a worker from it is
    fast (cheap restarts after a worker dies). It is started with the thread-limit
    variables set, so that a numpy imported by its preloaded ``__main__`` is already
    single-threaded; the pool initializer sets them again for modules imported later.

    ``preload`` names modules the server imports too, before it forks any worker (a module
    that warms a process up, e.g. ``zeigler._preload``); the server starts them while this
    process goes on, and every worker forked from it has them. It only applies when this
    call starts the server (the server is one per process and lives until the end).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    saved = {name: os.environ.get(name) for name in THREAD_LIMIT_VARS}
    os.environ.update(dict.fromkeys(THREAD_LIMIT_VARS, "1"))
    try:
        if preload:
            multiprocessing.set_forkserver_preload(["__main__", *preload])
        multiprocessing.forkserver.ensure_running()  # no-op when already running
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    return multiprocessing.get_context("forkserver")


def prepare_workers(preload: Sequence[str]) -> None:
    """Start the fork server of local workers now, with ``preload``, ahead of
    :func:`make_executor` (which then finds it running).

    The server imports the preload modules while the caller goes on with its own start-up
    (reading files, building the first populations), so the workers forked later start
    warm. Without ``forkserver`` (e.g. on Windows) this does nothing.
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        _process_context(preload)


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ZeiglerError(
            "dask.distributed is not installed: install zeigler[dask] "
            "(pip install 'zeigler[dask]') to use --scheduler"
        ) from exc
    return distributed


def _lost_task_errors() -> tuple[type[BaseException], ...]:
    """Exception types meaning "the task's worker went away", not "the task failed"."""
    errors: tuple[type[BaseException], ...] = (BrokenExecutor, CancelledError)
    if "distributed" in sys.modules:
        from distributed import KilledWorker

        errors += (KilledWorker,)
    return errors


class WorkerPool(Executor):
    """The executor of a run: serial, local threads or processes, or a dask cluster (see
    :func:`make_executor`).

    A context manager; leaving it stops the processes (and a local dask cluster) it started.
    ``submit`` goes to the current underlying :attr:`executor`; :meth:`restart` replaces that
    executor, which :meth:`map_batches` does by itself when a local worker process dies.

    Attributes:
        kind: ``"serial"``, ``"threads"``, ``"processes"``, ``"dask-local"`` or ``"dask"``.
        n_workers: worker threads or processes (for an existing dask cluster: those
            connected at start).
        restarts: how many times the underlying executor has been replaced.
    """

    def __init__(
        self,
        workers: int = 1,
        scheduler: str | None = None,
        *,
        threads: bool = False,
        connect_timeout: float = 5.0,
        preload: Sequence[str] = (),
    ) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ZeiglerError(f"number of workers must be an integer >= 1, got {workers!r}")
        if connect_timeout <= 0:
            raise ZeiglerError(f"connect timeout must be > 0 seconds, got {connect_timeout}")
        self.restarts = 0
        self._stack = contextlib.ExitStack()
        self._client: Any = None
        self._address: str | None = None
        self._mp_context: multiprocessing.context.BaseContext | None = None
        self.kind: PoolKind
        if scheduler is None:
            self.kind = "serial" if workers == 1 else "threads" if threads else "processes"
            self.n_workers = workers
            if self.kind == "processes":
                self._mp_context = _process_context(preload)
        else:
            self._start_dask(workers, scheduler, connect_timeout)
        self._executor = self._new_executor()

    # -- start-up

    def _start_dask(self, workers: int, scheduler: str, timeout: float) -> None:
        distributed = _import_distributed()
        try:
            if scheduler == "local":
                self.kind = "dask-local"
                self.n_workers = workers if workers > 1 else DEFAULT_LOCAL_CLUSTER_WORKERS
                try:
                    cluster = distributed.LocalCluster(
                        n_workers=self.n_workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        # No dashboard, and its HTTP endpoint on a free port rather than
                        # 8787, so that several runs (or a user's own cluster) can coexist.
                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    )
                except (OSError, RuntimeError) as exc:
                    raise ZeiglerError(f"could not start a local dask cluster: {exc}") from exc
                self._stack.callback(cluster.close)
                self._client = distributed.Client(cluster, set_as_default=False)
                self._stack.callback(self._client.close)
                self._address = str(cluster.scheduler_address)
            else:
                self.kind = "dask"
                self._address = _check_address(scheduler)
                if workers != 1:
                    _log.warning(
                        "workers=%d is ignored with a scheduler address: the cluster has"
                        " the workers it has",
                        workers,
                    )
                try:
                    client = distributed.Client(
                        self._address, timeout=timeout, set_as_default=False
                    )
                except (OSError, TimeoutError) as exc:
                    raise ZeiglerError(
                        f"cannot reach the dask scheduler at {scheduler} within {timeout:g} s"
                        f" ({exc}); start one with `dask scheduler` and `dask worker ADDRESS`,"
                        " or use --scheduler local"
                    ) from exc
                self._client = client
                self._stack.callback(client.close)
                try:
                    client.wait_for_workers(1, timeout=timeout)
                except (OSError, TimeoutError) as exc:
                    raise ZeiglerError(
                        f"the dask scheduler at {scheduler} has no workers"
                        f" (waited {timeout:g} s); start some with `dask worker {self._address}`"
                    ) from exc
                self.n_workers = len(client.nthreads())
        except BaseException:
            self._stack.close()
            raise

    def _new_executor(self) -> Executor:
        if self.kind == "serial":
            return SerialExecutor()
        if self.kind == "threads":
            limit_malloc_arenas()
            return ThreadPoolExecutor(max_workers=self.n_workers, thread_name_prefix="zeigler")
        if self.kind == "processes":
            return ProcessPoolExecutor(
                max_workers=self.n_workers,
                mp_context=self._mp_context,
                initializer=_limit_worker_threads,
            )
        executor: Executor = self._client.get_executor(pure=False)
        return executor

    # -- the Executor surface

    @property
    def executor(self) -> Executor:
        """The executor tasks currently go to (replaced by :meth:`restart`)."""
        return self._executor

    def describe(self) -> str:
        """One line for logs, e.g. ``"2 local processes"``."""
        if self.kind == "serial":
            return "serial (this process)"
        if self.kind == "threads":
            return f"{self.n_workers} threads"
        if self.kind == "processes":
            return f"{self.n_workers} local processes"
        where = "local dask cluster" if self.kind == "dask-local" else "dask cluster"
        return f"{where} at {self._address} ({self.n_workers} workers)"

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        return self._executor.submit(fn, *args, **kwargs)

    def restart(self) -> None:
        """Replace the underlying executor (a new process pool; a fresh dask executor).

        Tasks still pending on the old one are cancelled. A dask cluster itself is not
        restarted: its nannies replace dead workers on their own.
        """
        self._shutdown_executor(wait=False, cancel_futures=True)
        self._executor = self._new_executor()
        self.restarts += 1

    def _shutdown_executor(self, *, wait: bool, cancel_futures: bool) -> None:
        if self.kind.startswith("dask"):
            # ClientExecutor.shutdown has no cancel_futures: wait=False cancels instead.
            self._executor.shutdown(wait=wait and not cancel_futures)
        else:
            self._executor.shutdown(wait=wait, cancel_futures=cancel_futures)

    def map_batches(
        self, fn: Callable[[T], R], batches: Sequence[T], *, retries: int = 3
    ) -> list[R]:
        """``[fn(b) for b in batches]`` on the workers; see :func:`map_batches`."""
        return _map_batches(lambda: self._executor, self.restart, fn, batches, retries)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop the workers (and a local dask cluster); the pool cannot be used afterwards."""
        try:
            self._shutdown_executor(wait=wait, cancel_futures=cancel_futures)
        finally:
            self._stack.close()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        # After an error, do not wait for the tasks still queued.
        self.shutdown(wait=exc_type is None, cancel_futures=exc_type is not None)
        return False


def _check_address(scheduler: str) -> str:
    """The normalised dask address, or a ZeiglerError for one dask could not parse."""
    from distributed.comm import get_address_host_port, normalize_address

    try:
        address = str(normalize_address(scheduler))
        get_address_host_port(address)
    except ValueError as exc:
        raise ZeiglerError(
            f"invalid dask scheduler address {scheduler!r}: {exc}"
            " (expected e.g. tcp://HOST:8786, or 'local')"
        ) from exc
    return address


def make_executor(
    workers: int = 1,
    scheduler: str | None = None,
    *,
    threads: bool = False,
    connect_timeout: float = 5.0,
    preload: Sequence[str] = (),
) -> WorkerPool:
    """The executor of a run, to be used as a context manager.

    Args:
        workers: local worker processes (threads with ``threads``); 1 (the default) runs
            serially in this process. With
            ``scheduler="local"`` the number of dask workers (1 means
            :data:`DEFAULT_LOCAL_CLUSTER_WORKERS`); ignored with a scheduler address.
        scheduler: ``None`` (no dask), ``"local"`` (a ``LocalCluster`` of single-threaded
            worker processes, stopped when the context exits) or the address of an existing
            dask scheduler, e.g. ``"tcp://10.0.0.5:8786"``.
        threads: local workers are threads of this process: no pickling, one memory
            (caches shared), parallel only where the work releases the GIL.
        connect_timeout: seconds to wait for a scheduler to answer, and for it to have a worker.
        preload: modules local worker processes import before their first task (the fork
            server's preload, :func:`_process_context`): a warm-up that would otherwise
            delay every worker's first job.

    Raises:
        ZeiglerError: bad ``workers``, dask not installed, an invalid or unreachable scheduler
            address, or a scheduler without workers.
    """
    return WorkerPool(
        workers, scheduler, threads=threads, connect_timeout=connect_timeout, preload=preload
    )


# ---------------------------------------------------------------------------- map


def map_batches(
    executor: Executor, fn: Callable[[T], R], batches: Sequence[T], *, retries: int = 3
) -> list[R]:
    """Run ``fn(batch)`` for every batch as one task each; the results in batch order.

    Args:
        executor: a :class:`WorkerPool` (from :func:`make_executor`) or any Executor.
        fn: a picklable function of one batch.
        batches: the work, one task per element.
        retries: how many times a batch lost to a dead worker is re-submitted; a batch lost
            ``retries + 1`` times raises. Only lost batches are re-run; finished ones are kept.

    Raises:
        ZeiglerError: a batch was lost more than ``retries`` times, or ``executor`` is a
            plain process pool that broke (a :class:`WorkerPool` rebuilds its pool instead).
        Exception: whatever ``fn`` raised, unchanged and not retried; the batches not yet
            started are cancelled.
    """
    if isinstance(executor, WorkerPool):
        return executor.map_batches(fn, batches, retries=retries)
    return _map_batches(lambda: executor, None, fn, batches, retries)


class _Missing:
    pass


_MISSING = _Missing()


def _map_batches(
    current: Callable[[], Executor],
    restart: Callable[[], None] | None,
    fn: Callable[[T], R],
    batches: Sequence[T],
    retries: int,
) -> list[R]:
    if retries < 0:
        raise ZeiglerError(f"retries must be >= 0, got {retries}")
    lost_errors = _lost_task_errors()
    results: list[R | _Missing] = [_MISSING] * len(batches)
    losses = [0] * len(batches)
    todo = list(range(len(batches)))
    while todo:
        lost, broken, reason = _run_round(current(), fn, batches, todo, results, lost_errors)
        for i in lost:
            losses[i] += 1
        if broken:  # rebuild first, so that the pool is usable even if we give up below
            if restart is None:
                raise ZeiglerError(
                    f"the worker pool broke ({reason}); use zeigler.parallel.make_executor,"
                    " whose pool restarts itself"
                )
            restart()
        if worst := [i for i in lost if losses[i] > retries]:
            raise ZeiglerError(
                f"batch {worst[0]} was lost {losses[worst[0]]} times (workers died running it:"
                f" {reason}); giving up after {retries} retries"
            )
        if lost:
            _log.warning(
                "lost %d of %d batches to a dead worker (%s); re-running them",
                len(lost),
                len(batches),
                reason,
            )
        todo = lost
    return [r for r in results if not isinstance(r, _Missing)]


def _run_round(
    executor: Executor,
    fn: Callable[[T], R],
    batches: Sequence[T],
    todo: list[int],
    results: list[R | _Missing],
    lost_errors: tuple[type[BaseException], ...],
) -> tuple[list[int], bool, str]:
    """Submit the ``todo`` batches, fill ``results``; return (lost batches, pool broken, why)."""
    pending: dict[Future[R], int] = {}
    lost: list[int] = []
    broken = False
    reason = ""

    def settle(future: Future[R], i: int) -> None:
        nonlocal broken, reason
        try:
            results[i] = future.result()
        except lost_errors as exc:
            lost.append(i)
            broken = broken or isinstance(exc, BrokenExecutor)
            reason = reason or f"{type(exc).__name__}: {exc}"

    try:
        for k, i in enumerate(todo):
            try:
                future = executor.submit(fn, batches[i])
            except BrokenExecutor as exc:  # the pool broke while we were still submitting
                lost.extend(todo[k:])
                broken = True
                reason = reason or f"{type(exc).__name__}: {exc}"
                break
            if future.done():  # serial: settle at once, so an error stops the submissions
                settle(future, i)
            else:
                pending[future] = i
        for future in as_completed(list(pending)):
            settle(future, pending.pop(future))
    except BaseException:
        for future in pending:
            future.cancel()
        raise
    lost.sort()
    return lost, broken, reason
