"""A run directory on disk, checkpointed atomically after every generation.

Layout::

    config.json       format version and the run's configuration (written once)
    checkpoint.json   the complete state after the last finished generation
    history.jsonl     one JSON line per finished generation (rewritten from the checkpoint)
    *.rule            rule files written by the run (best-so-far sets, ...)
    run.lock          held (``fcntl.flock``) by the one process writing the run

Every file is written to a temporary file in the same directory and renamed
over the old one (``os.replace``), so a crash leaves either the old or the new
version, never half a file. ``history.jsonl`` is derived from the lines stored
in the checkpoint, so a crash between the two writes never duplicates a line.
A run has one writer: :meth:`RunDirectory.lock` takes ``run.lock`` or says who
holds it; the kernel drops the lock of a process that ends, however it ends, so
a killed run never blocks the next. Files are read through :meth:`RunDirectory.member`,
which refuses a symbolic link that leads out of the directory, and JSON through
:mod:`zeigler.jsonload` (docs/usage.md, "The run directory").
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import queue
import socket
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rulelang.errors import ZeiglerError
from zeigler import jsonload

__all__ = [
    "LOCK_FILE",
    "RUN_FORMAT",
    "Fragment",
    "RunBusyError",
    "RunDirectory",
    "RunLock",
    "atomic_write_json",
    "atomic_write_text",
    "canonical",
    "dumps",
    "read_json",
]

RUN_FORMAT = "zeigler-run/1"
#: The file whose lock marks the one process writing a run.
LOCK_FILE = "run.lock"


def _file_mode() -> int:
    """0o666 minus the process umask (what ``open`` would give; mkstemp gives 0o600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


class Fragment:
    """Ready-made canonical compact JSON text, spliced into :func:`dumps` output as is.

    Lets a large, mostly unchanged part of the checkpoint (master sets, history lines)
    be encoded from per-item cached texts instead of from scratch every generation.
    """

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text


def canonical(obj: Any) -> str:
    """Compact canonical JSON of ``obj`` (sorted keys, no NaN), without a newline."""
    return json.dumps(obj, sort_keys=True, allow_nan=False, separators=(",", ":"))


def dumps(obj: Any, *, compact: bool = False) -> str:
    """Canonical JSON text: sorted keys, no NaN, trailing newline; two-space indent unless compact.

    ``compact`` is for the checkpoint, rewritten every generation: indentation forces
    Python's pure-Python encoder (the default run's final checkpoint: 0.094 s indented,
    0.011 s compact). :class:`Fragment` values are spliced in verbatim (compact only).
    """
    if not compact:
        return json.dumps(obj, sort_keys=True, indent=2, allow_nan=False) + "\n"
    frags: list[str] = []

    def placeholder(o: object) -> str:
        if not isinstance(o, Fragment):
            raise TypeError(f"Object of type {type(o).__name__} is not JSON serializable")
        frags.append(o.text)
        return f"\x00{nonce}:{len(frags) - 1}\x00"

    nonce = f"fragment {id(frags):x}"  # NULs and an address: no real string looks like it
    text = json.dumps(
        obj, sort_keys=True, allow_nan=False, separators=(",", ":"), default=placeholder
    )
    for k, frag in enumerate(frags):
        text = text.replace(f'"\\u0000{nonce}:{k}\\u0000"', frag, 1)
    return text + "\n"


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and ``os.replace`` (fsynced)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, _FILE_MODE)
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, compact: bool = False) -> None:
    """Write ``obj`` as canonical JSON (:func:`dumps`) atomically."""
    atomic_write_text(path, dumps(obj, compact=compact))


def read_json(path: str | os.PathLike[str]) -> Any:
    """Parse a JSON file (:func:`zeigler.jsonload.load`); a missing, broken or hostile
    file is a ZeiglerError naming it."""
    return jsonload.load(path)


class RunBusyError(ZeiglerError):
    """Raised when another process is writing the run directory."""


class RunLock:
    """The one writer of a run directory: an exclusive ``fcntl.flock`` on its ``run.lock``.

    The file holds who has the lock (command, pid, host, since when) while it is
    held, for the message another process gets; it is emptied on release, and its
    content is never trusted: the lock is the kernel's, gone with the process.
    """

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.path = directory / LOCK_FILE
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self, command: str) -> None:
        """Take the lock for ``command``, then check that the directory can be written.

        Raises:
            RunBusyError: another process holds it (named in the message).
            ZeiglerError: the directory cannot be written.
        """
        if self._fd is not None:
            return
        where = self.directory
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
        except OSError as e:
            raise ZeiglerError(
                f"{where}: cannot write the run directory: {e.strerror or e}"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 512, 0).decode("utf-8", "replace").strip()
            os.close(fd)
            raise RunBusyError(
                f"{where}: the run is being written by {holder or 'another process'}; "
                "a run has one writer: wait for it to end, or stop it (Ctrl-C saves)"
            ) from None
        try:
            stamp = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
            text = f"{command} (pid {os.getpid()} on {socket.gethostname()}, since {stamp})\n"
            os.ftruncate(fd, 0)
            os.pwrite(fd, text.encode("utf-8"), 0)
            _check_writable(where)
        except (OSError, ZeiglerError) as e:
            os.close(fd)
            if isinstance(e, ZeiglerError):
                raise
            raise ZeiglerError(
                f"{where}: cannot write the run directory: {e.strerror or e}"
            ) from None
        self._fd = fd

    def __del__(self) -> None:  # a writer dropped without close() lets go too
        with contextlib.suppress(Exception):
            self.release()

    def release(self) -> None:
        """Give the lock up (and empty the file); nothing when not held."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing drops the flock


def _check_writable(directory: Path) -> None:
    """Raise a ZeiglerError unless a file can be made (and renamed) in ``directory``."""
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".write-check.", suffix=".tmp")
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise ZeiglerError(
            f"{directory}: cannot write the run directory: {e.strerror or e}"
        ) from None


class BackgroundWriter:
    """Writes files atomically, one after another in submission order, on a thread.

    The caller hands over a consistent snapshot (text, or a job that encodes one) and
    goes on computing while the encoding, the write and its fsync happen — with
    worker processes the main process would only wait meanwhile. :meth:`flush` waits
    for everything submitted. A failed write is raised (as a ZeiglerError) by the
    next :meth:`submit` or :meth:`flush`, and nothing after it is written.
    """

    def __init__(self) -> None:
        self._queue: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="rundir-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self._error is None:
                    item()
            except BaseException as e:  # reported to the main thread
                self._error = e
            finally:
                self._queue.task_done()

    def _raise(self) -> None:
        if self._error is not None:
            e, self._error = self._error, None
            raise ZeiglerError(f"cannot write the run directory: {e}") from e

    def submit(self, path: Path, text: str) -> None:
        self.submit_job(lambda: atomic_write_text(path, text))

    def submit_job(self, job: Callable[[], None]) -> None:
        self._raise()
        self._queue.put(job)

    def flush(self) -> None:
        self._queue.join()
        self._raise()

    def close(self) -> None:
        self.flush()
        self._queue.put(None)
        self._thread.join()


class RunDirectory:
    """One run's directory: configuration, checkpoint, history lines and rule files.

    With :meth:`write_in_background`, checkpoints, history and rule files are written
    by a :class:`BackgroundWriter` (same order, each atomic); :meth:`flush` waits.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._writer: BackgroundWriter | None = None
        self._lock = RunLock(self.path)
        # history lines already encoded (the lines, then their texts): lines only grow
        self._lines: list[dict[str, Any]] = []
        self._line_texts: list[str] = []

    @property
    def run_file(self) -> Path:
        return self.path / "config.json"

    @property
    def checkpoint_file(self) -> Path:
        return self.path / "checkpoint.json"

    @property
    def history_file(self) -> Path:
        return self.path / "history.jsonl"

    def member(self, name: str) -> Path:
        """The file ``name`` of the run directory, to read.

        Raises:
            ZeiglerError: it is a symbolic link that leads out of the directory
                (what it leads to is never read, nor shown).
        """
        target = self.path / name
        if target.is_symlink():
            inside = os.path.realpath(self.path)
            if os.path.commonpath([inside, os.path.realpath(target)]) != inside:
                raise ZeiglerError(
                    f"{target}: a symbolic link out of the run directory; a run directory "
                    "holds its own files"
                )
        return target

    def exists(self) -> bool:
        """True when the directory holds a run (its ``config.json``)."""
        return self.run_file.is_file()

    def lock(self, command: str) -> None:
        """Become the run's one writer (:class:`RunLock`); :meth:`close` lets go.

        Raises:
            RunBusyError: another process writes the run.
            ZeiglerError: the directory cannot be written.
        """
        self._lock.acquire(command)

    @classmethod
    def create(
        cls, path: str | os.PathLike[str], config: dict[str, Any], *, command: str = "zeigler"
    ) -> RunDirectory:
        """Make a new run directory (it must not hold a run already) and become its writer."""
        rd = cls(path)
        try:
            rd.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ZeiglerError(f"{rd.path}: cannot create run directory: {e.strerror or e}") from e
        rd.lock(command)
        try:
            if rd.exists():
                raise ZeiglerError(f"{rd.path}: already holds a run (use --resume to continue it)")
            try:
                atomic_write_json(rd.run_file, {"format": RUN_FORMAT, "config": config})
            except OSError as e:
                raise ZeiglerError(f"{rd.run_file}: cannot write: {e.strerror or e}") from None
        except BaseException:
            rd.close()
            raise
        return rd

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, writer: str | None = None) -> RunDirectory:
        """Open an existing run directory, checking its format version; with ``writer``
        (the command), become its one writer first (:meth:`lock`)."""
        rd = cls(path)
        if not rd.exists():
            raise ZeiglerError(f"{rd.path}: not a run directory (no config.json)")
        if writer is not None:
            rd.lock(writer)
        try:
            meta = read_json(rd.member(rd.run_file.name))
        except BaseException:
            rd.close()
            raise
        if not isinstance(meta, dict) or meta.get("format") != RUN_FORMAT:
            found = meta.get("format") if isinstance(meta, dict) else None
            raise ZeiglerError(
                f"{rd.run_file}: unsupported run format {found!r} (expected {RUN_FORMAT!r})"
            )
        return rd

    @property
    def config(self) -> dict[str, Any]:
        """The configuration the run was created with."""
        meta = read_json(self.member(self.run_file.name))
        cfg = meta.get("config") if isinstance(meta, dict) else None
        if not isinstance(cfg, dict):
            raise ZeiglerError(f"{self.run_file}: no configuration object")
        return cfg

    def has_checkpoint(self) -> bool:
        return self.checkpoint_file.is_file()

    def write_in_background(self) -> None:
        """From now on, write files on a background thread (call :meth:`flush` at the end)."""
        if self._writer is None:
            self._writer = BackgroundWriter()

    def flush(self) -> None:
        """Wait until every file submitted so far is written (no-op when writing inline)."""
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        """Flush and stop the background writer, if any, and give up the lock."""
        try:
            if self._writer is not None:
                w, self._writer = self._writer, None
                w.close()
        finally:
            self._lock.release()

    def _write(self, path: Path, text: str) -> None:
        if self._writer is None:
            atomic_write_text(path, text)
        else:
            self._writer.submit(path, text)

    def save_checkpoint(self, state: dict[str, Any]) -> None:
        """Write the complete state atomically; ``state["history_lines"]``, if present, is
        also written out as ``history.jsonl`` (after the checkpoint).

        Lines already written by an earlier call (the same dict objects, in order)
        are not encoded again: a run's history grows by a few lines a generation.
        """
        lines = state.get("history_lines")
        if lines is None:
            self._write(self.checkpoint_file, dumps(state, compact=True))
            return
        snapshot = list(lines)  # the caller goes on appending to its list

        def job() -> None:
            texts = self._encode_lines(snapshot)
            frag = Fragment("[" + ",".join(texts) + "]")
            ck = dumps({**state, "history_lines": frag}, compact=True)
            atomic_write_text(self.checkpoint_file, ck)
            atomic_write_text(self.history_file, "".join(t + "\n" for t in texts))

        if self._writer is None:
            job()
        else:  # encoded on the writer thread too (``state`` must be a snapshot)
            self._writer.submit_job(job)

    def _encode_lines(self, lines: list[dict[str, Any]]) -> list[str]:
        known = len(self._lines)
        if len(lines) < known or any(a is not b for a, b in zip(lines, self._lines, strict=False)):
            self._lines, self._line_texts, known = [], [], 0
        for line in lines[known:]:
            self._lines.append(line)
            self._line_texts.append(canonical(line))
        return self._line_texts

    def read_checkpoint(self) -> dict[str, Any]:
        """The last checkpoint as it is on disk (nothing written)."""
        state = read_json(self.member(self.checkpoint_file.name))
        if not isinstance(state, dict):
            raise ZeiglerError(f"{self.checkpoint_file}: not a checkpoint object")
        return state

    def load_checkpoint(
        self, check: Callable[[dict[str, Any]], None] | None = None
    ) -> dict[str, Any]:
        """The last checkpoint, passed to ``check`` (which raises for a bad one); then
        ``history.jsonl`` is repaired from it if a crash left it stale."""
        state = self.read_checkpoint()
        if check is not None:
            check(state)
        lines = state.get("history_lines")
        if isinstance(lines, list):
            text = self._history_text(lines)
            try:
                current = self.history_file.read_text(encoding="utf-8")
            except FileNotFoundError:
                current = None
            if current != text:
                atomic_write_text(self.history_file, text)
        return state

    def append_history(self, lines: list[dict[str, Any]]) -> None:
        """Add lines to ``history.jsonl`` (rewritten whole, atomically).

        Callers that checkpoint should keep the lines in ``state["history_lines"]``
        instead, which :meth:`save_checkpoint` writes out, so that a crash between
        the two writes can never duplicate a line.
        """
        self._write_history(self.read_history() + list(lines))

    def read_history(self) -> list[dict[str, Any]]:
        """The history lines written so far."""
        path = self.member(self.history_file.name)
        try:
            with open(path, "rb") as f:
                data = f.read(jsonload.MAX_FILE_BYTES + 1)
        except FileNotFoundError:
            return []
        except OSError as e:
            raise ZeiglerError(f"{path}: cannot read: {e.strerror or e}") from None
        if len(data) > jsonload.MAX_FILE_BYTES:
            raise ZeiglerError(f"{path}: larger than {jsonload.MAX_FILE_BYTES // 2**20} MB")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise ZeiglerError(f"{path}: not UTF-8 text") from None
        out = []
        for n, line in enumerate(text.splitlines(), 1):
            if line.strip():
                out.append(jsonload.loads(line, source=str(path), first_line=n))
        return out

    @staticmethod
    def _history_text(lines: list[dict[str, Any]]) -> str:
        return "".join(canonical(x) + "\n" for x in lines)

    def _write_history(self, lines: list[dict[str, Any]]) -> None:
        atomic_write_text(self.history_file, self._history_text(lines))

    def write_rule_file(self, name: str, text: str) -> Path:
        """Write a rule file (``name`` without directories) atomically; returns its path."""
        if not name or Path(name).name != name or name.startswith("."):
            raise ZeiglerError(f"bad rule file name {name!r}")
        target = self.path / name
        self._write(target, text)
        return target
