"""Tests of zeigler.parallel: serial / process / dask executors, order, faults, errors."""

from __future__ import annotations

import functools
import os
import platform
import signal
import sys
import time
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from rulelang.errors import ZeiglerError
from zeigler.parallel import (
    SerialExecutor,
    WorkerPool,
    batch_ranges,
    make_executor,
    map_batches,
)

# ---------------------------------------------------------------------------- task functions
# Module level, so that worker processes can unpickle them.


def _square_sum(batch: range) -> tuple[int, ...]:
    """A deterministic batch result that shows which items it covered."""
    return tuple(i * i + 7 for i in batch)


def _slow_first(batch: range) -> list[int]:
    """Finishes later the earlier its batch comes, to scramble the completion order."""
    time.sleep(0.05 * max(0, 4 - batch.start))
    return list(batch)


def _die_once(marker_dir: str, batch: range) -> list[int]:
    """Records each run; kills its own worker the first time it sees batch 2, then behaves.

    Batch 2 waits before dying, so that batches 0 and 1 have surely finished by then.
    """
    (Path(marker_dir) / f"ran-{batch.start}-{os.getpid()}-{time.monotonic_ns()}").touch()
    marker = Path(marker_dir) / f"died-{batch.start}"
    if batch.start == 2 and not marker.exists():
        marker.touch()
        time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGKILL)
    return [i * 10 for i in batch]


def _runs(marker_dir: Path, n: int) -> list[int]:
    """How many times each of batches 0..n-1 was started by :func:`_die_once`."""
    starts = [int(p.name.split("-")[1]) for p in marker_dir.glob("ran-*")]
    return [starts.count(i) for i in range(n)]


def _always_die(batch: range) -> list[int]:
    os.kill(os.getpid(), signal.SIGKILL)
    return list(batch)  # pragma: no cover - never reached


def _fail_on(bad: int, batch: range) -> list[int]:
    if bad in batch:
        raise ValueError(f"bad item {bad}")
    return list(batch)


def _raise_zeigler(batch: range) -> None:
    raise ZeiglerError("from the task")


def _thread_env(batch: range) -> list[str | None]:
    return [os.environ.get("OMP_NUM_THREADS") for _ in batch]


def _noisy(seeds: list[np.random.SeedSequence]) -> list[bytes]:
    """A random result per item, drawn from that item's own seed (the recommended pattern)."""
    return [np.random.default_rng(seed).normal(size=5).tobytes() for seed in seeds]


def _pid(batch: range) -> int:
    time.sleep(0.05)
    return os.getpid()


BATCHES = batch_ranges(23, 4)
EXPECTED = [_square_sum(b) for b in BATCHES]


# ---------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def process_pool() -> Iterator[WorkerPool]:
    with make_executor(workers=2) as pool:
        yield pool


@pytest.fixture(scope="module")
def dask_pool() -> Iterator[WorkerPool]:
    pytest.importorskip("distributed")
    with make_executor(workers=2, scheduler="local") as pool:
        yield pool


@pytest.fixture(params=["serial", "threads", "processes", "dask-local"])
def any_pool(request: pytest.FixtureRequest) -> Iterator[WorkerPool]:
    if request.param == "serial":
        with make_executor() as pool:
            yield pool
    elif request.param == "threads":
        with make_executor(workers=2, threads=True) as pool:
            assert pool.kind == "threads" and pool.n_workers == 2
            assert pool.describe() == "2 threads"
            yield pool
    else:
        name = "process_pool" if request.param == "processes" else "dask_pool"
        yield request.getfixturevalue(name)


# ---------------------------------------------------------------------------- batch_ranges


@pytest.mark.parametrize(
    ("n", "size", "expected"),
    [
        (0, 3, []),
        (1, 3, [range(0, 1)]),
        (6, 3, [range(0, 3), range(3, 6)]),
        (7, 3, [range(0, 3), range(3, 6), range(6, 7)]),
        (5, 10, [range(0, 5)]),
    ],
    ids=["empty", "one", "exact", "remainder", "one-short-batch"],
)
def test_batch_ranges(n: int, size: int, expected: list[range]) -> None:
    got = batch_ranges(n, size)
    assert got == expected
    assert [i for r in got for i in r] == list(range(n))


def test_batch_ranges_partition_exhaustively() -> None:
    for n in range(40):
        for size in range(1, 12):
            got = batch_ranges(n, size)
            assert [i for r in got for i in r] == list(range(n))
            assert len(got) == -(-n // size)
            assert all(len(r) == size for r in got[:-1])
            assert all(1 <= len(r) <= size for r in got)


@pytest.mark.parametrize(("n", "size"), [(-1, 3), (5, 0), (5, -2)], ids=["neg-n", "zero", "neg"])
def test_batch_ranges_rejects_bad_numbers(n: int, size: int) -> None:
    with pytest.raises(ZeiglerError):
        batch_ranges(n, size)


# ---------------------------------------------------------------------------- executors


def test_serial_executor_runs_inside_submit() -> None:
    calls: list[int] = []
    ex = SerialExecutor()
    fut = ex.submit(calls.append, 5)
    assert fut.done() and calls == [5]
    bad = ex.submit(int, "x")
    assert isinstance(bad.exception(), ValueError)
    ex.shutdown()
    with pytest.raises(RuntimeError):
        ex.submit(int, "1")


def test_kinds_and_description(process_pool: WorkerPool) -> None:
    with make_executor() as serial:
        assert serial.kind == "serial" and isinstance(serial.executor, SerialExecutor)
        assert "serial" in serial.describe()
    assert process_pool.kind == "processes" and process_pool.n_workers == 2
    assert isinstance(process_pool.executor, ProcessPoolExecutor)
    assert process_pool.describe() == "2 local processes"


@pytest.mark.parametrize("workers", [0, -3, 1.5, True], ids=["zero", "neg", "float", "bool"])
def test_bad_worker_count(workers: object) -> None:
    with pytest.raises(ZeiglerError, match="workers"):
        make_executor(workers=workers)  # type: ignore[arg-type]


def test_same_results_whatever_the_executor(any_pool: WorkerPool) -> None:
    assert any_pool.map_batches(_square_sum, BATCHES) == EXPECTED
    assert map_batches(any_pool, _square_sum, BATCHES) == EXPECTED
    assert any_pool.map_batches(_square_sum, []) == []


def test_seeded_results_are_byte_identical(any_pool: WorkerPool) -> None:
    """Per-item seeds from one SeedSequence: same bytes whatever the executor or batch size."""
    seeds = np.random.SeedSequence(20261212).spawn(13)
    with make_executor() as serial:
        reference = b"".join(x for b in serial.map_batches(_noisy, [seeds]) for x in b)
    for size in (1, 4, 13):
        batches = [seeds[r.start : r.stop] for r in batch_ranges(13, size)]
        per_batch = any_pool.map_batches(_noisy, batches)
        assert b"".join(x for b in per_batch for x in b) == reference


def test_pool_is_an_executor(any_pool: WorkerPool) -> None:
    fut: Future[tuple[int, ...]] = any_pool.submit(_square_sum, range(3))
    assert fut.result(timeout=60) == (7, 8, 11)


def test_order_is_batch_order_not_completion_order(any_pool: WorkerPool) -> None:
    batches = batch_ranges(6, 1)
    assert any_pool.map_batches(_slow_first, batches) == [[i] for i in range(6)]


def test_work_is_spread_over_processes(process_pool: WorkerPool) -> None:
    pids = set(process_pool.map_batches(_pid, batch_ranges(8, 1)))
    assert os.getpid() not in pids and len(pids) == 2


def test_workers_run_single_threaded_blas(process_pool: WorkerPool) -> None:
    assert process_pool.map_batches(_thread_env, [range(1), range(1)]) == [["1"], ["1"]]


def test_map_batches_on_a_plain_executor() -> None:
    with ProcessPoolExecutor(max_workers=1) as ex:
        assert map_batches(ex, _square_sum, BATCHES[:3]) == EXPECTED[:3]


def test_negative_retries_rejected() -> None:
    with make_executor() as pool, pytest.raises(ZeiglerError, match="retries"):
        pool.map_batches(_square_sum, BATCHES, retries=-1)


# ---------------------------------------------------------------------------- errors of fn


def test_fn_error_propagates_unchanged(any_pool: WorkerPool) -> None:
    with pytest.raises(ValueError, match="bad item 9"):
        any_pool.map_batches(functools.partial(_fail_on, 9), BATCHES)
    with pytest.raises(ZeiglerError, match="from the task"):
        any_pool.map_batches(_raise_zeigler, BATCHES[:2])
    # the pool is still usable afterwards, and was not restarted for an error of fn
    restarts = any_pool.restarts
    assert any_pool.map_batches(_square_sum, BATCHES) == EXPECTED
    assert any_pool.restarts == restarts


def test_serial_stops_at_the_first_error() -> None:
    seen: list[int] = []

    def record(batch: range) -> None:
        seen.append(batch.start)
        if batch.start == 4:
            raise ValueError("stop")

    with make_executor() as pool, pytest.raises(ValueError, match="stop"):
        pool.map_batches(record, BATCHES)
    assert seen == [0, 4]


# ---------------------------------------------------------------------------- dead workers


@pytest.mark.parametrize("kind", ["processes", "dask-local"])
def test_killed_worker_reruns_only_lost_batches(
    kind: str, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    pool: WorkerPool = request.getfixturevalue(
        "process_pool" if kind == "processes" else "dask_pool"
    )
    batches = batch_ranges(6, 1)
    fn = functools.partial(_die_once, str(tmp_path))
    assert pool.map_batches(fn, batches) == [[i * 10] for i in range(6)]
    runs = _runs(tmp_path, 6)
    assert runs[2] == 2  # the batch whose worker died ran again ...
    assert runs[0] == runs[1] == 1  # ... but not the batches finished before the death
    # the pool keeps working after the loss
    assert pool.map_batches(_square_sum, BATCHES) == EXPECTED


def test_process_pool_restarts_after_a_death(tmp_path: Path) -> None:
    with make_executor(workers=2) as pool:
        first = pool.executor
        fn = functools.partial(_die_once, str(tmp_path))
        assert pool.map_batches(fn, batch_ranges(4, 1)) == [[0], [10], [20], [30]]
        assert pool.restarts == 1 and pool.executor is not first


def test_a_loss_is_logged(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with make_executor(workers=2) as pool:
        fn = functools.partial(_die_once, str(tmp_path))
        pool.map_batches(fn, batch_ranges(3, 1))
    messages = [r.getMessage() for r in caplog.records if r.name == "zeigler.parallel"]
    assert any("dead worker" in m and "re-running them" in m for m in messages)


def test_killed_dask_worker_is_retried_by_map_batches(tmp_path: Path) -> None:
    """With no retries left to dask itself, the loss surfaces as KilledWorker; we re-run it."""
    dask = pytest.importorskip("dask")
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        make_executor(workers=2, scheduler="local") as pool,
    ):
        fn = functools.partial(_die_once, str(tmp_path))
        assert pool.map_batches(fn, batch_ranges(4, 1)) == [[0], [10], [20], [30]]
        assert _runs(tmp_path, 4)[2] == 2
        with pytest.raises(ZeiglerError, match="lost 1 times"):
            pool.map_batches(_always_die, [range(1)], retries=0)


def test_batch_that_always_kills_its_worker_gives_up() -> None:
    with make_executor(workers=2) as pool:
        t0 = time.monotonic()
        with pytest.raises(ZeiglerError, match="lost 2 times"):
            pool.map_batches(_always_die, [range(1)], retries=1)
        assert time.monotonic() - t0 < 30
        assert pool.restarts == 2


def test_plain_broken_process_pool_is_a_clear_error() -> None:
    with ProcessPoolExecutor(max_workers=1) as ex, pytest.raises(ZeiglerError, match="broke"):
        map_batches(ex, _always_die, [range(1)])


# ---------------------------------------------------------------------------- dask start-up


def test_local_cluster_workers(dask_pool: WorkerPool) -> None:
    assert dask_pool.kind == "dask-local" and dask_pool.n_workers == 2
    assert "local dask cluster at tcp://" in dask_pool.describe()


def test_unreachable_scheduler_is_a_quick_clear_error() -> None:
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    with pytest.raises(
        ZeiglerError, match=r"cannot reach the dask scheduler at tcp://127\.0\.0\.1:1"
    ):
        make_executor(scheduler="tcp://127.0.0.1:1", connect_timeout=1.0)
    assert time.monotonic() - t0 < 10


@pytest.mark.parametrize("address", ["localhost", "foo://x:1", "nonsense::"])
def test_invalid_scheduler_address(address: str) -> None:
    pytest.importorskip("distributed")
    with pytest.raises(ZeiglerError, match="invalid dask scheduler address"):
        make_executor(scheduler=address)


def test_existing_scheduler_address(dask_pool: WorkerPool) -> None:
    address = dask_pool.describe().split(" at ")[1].split(" ")[0]
    with make_executor(scheduler=address) as remote:
        assert remote.kind == "dask" and remote.n_workers == 2
        assert remote.map_batches(_square_sum, BATCHES) == EXPECTED
    # closing a client of an existing cluster leaves the cluster running
    assert dask_pool.map_batches(_square_sum, BATCHES[:2]) == EXPECTED[:2]


def test_missing_dask_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def no_distributed(name: str, *args: object, **kwargs: object) -> object:
        if name == "distributed" or name.startswith("distributed."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_distributed)
    with pytest.raises(ZeiglerError, match=r"install zeigler\[dask\]"):
        make_executor(scheduler="local")


_PRELOAD_SCRIPT = """
import sys
from zeigler.parallel import make_executor, prepare_workers

def loaded(names):
    return [name in sys.modules for name in names]

def main():
    names = ["zeigler._preload", "robotsim.batch"]
    prepare_workers(("zeigler._preload",))   # the server starts warming up now
    with make_executor(workers=2, preload=("zeigler._preload",)) as pool:
        print(pool.map_batches(loaded, [names] * 2))
    with make_executor(workers=2) as pool:  # the one fork server, warm for every pool
        print(pool.map_batches(loaded, [names] * 2))
    print(loaded(names))

if __name__ == "__main__":
    main()
"""


def test_workers_start_from_a_warm_fork_server(tmp_path: Path) -> None:
    """The preload is imported by the fork server, so workers have it before any task;
    the main process never imports it. (A fresh interpreter: the fork server is one per
    process, and this test process may have started it already.)"""
    import multiprocessing
    import subprocess
    import sys

    if "forkserver" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork server on this platform")
    script = tmp_path / "preload_check.py"
    script.write_text(_PRELOAD_SCRIPT, encoding="utf-8")
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=True
    )
    warm = "[[True, True], [True, True]]"
    first, second, here = out.stdout.splitlines()
    assert first == second == warm
    assert here.startswith("[False,")  # the preload is the workers' business


def test_malloc_arenas_are_limited_unless_the_user_set_them(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from zeigler.parallel import limit_malloc_arenas

    monkeypatch.setenv("MALLOC_ARENA_MAX", "4")
    assert limit_malloc_arenas() is False  # the user's setting stands
    monkeypatch.delenv("MALLOC_ARENA_MAX")
    glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert limit_malloc_arenas() is glibc
