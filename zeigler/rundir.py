"""A run directory on disk, checkpointed atomically after every generation (issue 5 item 7).

Layout::

    config.json       format version and the run's configuration (written once)
    checkpoint.json   the complete state after the last finished generation
    history.jsonl     one JSON line per finished generation (rewritten from the checkpoint)
    *.rule            rule files written by the run (best-so-far sets, ...)

Every file is written to a temporary file in the same directory and renamed
over the old one (``os.replace``), so a crash leaves either the old or the new
version, never half a file. ``history.jsonl`` is derived from the lines stored
in the checkpoint, so a crash between the two writes never duplicates a line.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rulelang.errors import ZeiglerError

__all__ = [
    "RUN_FORMAT",
    "Fragment",
    "RunDirectory",
    "atomic_write_json",
    "atomic_write_text",
    "canonical",
    "dumps",
    "read_json",
]

RUN_FORMAT = "zeigler-run/1"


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
    """Parse a JSON file; a missing or broken file is a ZeiglerError naming it."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise ZeiglerError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ZeiglerError(f"{path}: cannot read: {e}") from e
    except json.JSONDecodeError as e:
        raise ZeiglerError(f"{path}:{e.lineno}:{e.colno}: invalid JSON: {e.msg}") from e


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

    def exists(self) -> bool:
        """True when the directory holds a run (its ``config.json``)."""
        return self.run_file.is_file()

    @classmethod
    def create(cls, path: str | os.PathLike[str], config: dict[str, Any]) -> RunDirectory:
        """Make a new run directory (it must not hold a run already)."""
        rd = cls(path)
        if rd.exists():
            raise ZeiglerError(f"{rd.path}: already holds a run (use --resume to continue it)")
        try:
            rd.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ZeiglerError(f"{rd.path}: cannot create run directory: {e}") from e
        atomic_write_json(rd.run_file, {"format": RUN_FORMAT, "config": config})
        return rd

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> RunDirectory:
        """Open an existing run directory, checking its format version."""
        rd = cls(path)
        if not rd.exists():
            raise ZeiglerError(f"{rd.path}: not a run directory (no config.json)")
        meta = read_json(rd.run_file)
        if not isinstance(meta, dict) or meta.get("format") != RUN_FORMAT:
            found = meta.get("format") if isinstance(meta, dict) else None
            raise ZeiglerError(
                f"{rd.run_file}: unsupported run format {found!r} (expected {RUN_FORMAT!r})"
            )
        return rd

    @property
    def config(self) -> dict[str, Any]:
        """The configuration the run was created with."""
        meta = read_json(self.run_file)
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
        """Flush and stop the background writer, if any."""
        if self._writer is not None:
            w, self._writer = self._writer, None
            w.close()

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

    def load_checkpoint(self) -> dict[str, Any]:
        """The last checkpoint; ``history.jsonl`` is repaired from it if a crash left it stale."""
        state = read_json(self.checkpoint_file)
        if not isinstance(state, dict):
            raise ZeiglerError(f"{self.checkpoint_file}: not a checkpoint object")
        lines = state.get("history_lines")
        if lines is not None:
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
        try:
            old = self.history_file.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            old = []
        existing = [json.loads(x) for x in old if x.strip()]
        self._write_history(existing + list(lines))

    def read_history(self) -> list[dict[str, Any]]:
        """The history lines written so far."""
        try:
            text = self.history_file.read_text(encoding="utf-8")
        except FileNotFoundError:
            return []
        out = []
        for n, line in enumerate(text.splitlines(), 1):
            if line.strip():
                try:
                    out.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise ZeiglerError(f"{self.history_file}:{n}: invalid JSON: {e.msg}") from e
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
