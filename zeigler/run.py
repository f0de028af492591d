"""A ``zeigler evolve`` run: its configuration, its run directory and its coordinator, from
the first generation to the last and across resumptions (docs/design.md §6, §8.9).

:class:`RunSpec` is what ``config.json`` holds; :class:`Run` makes a new run or resumes
one, steps it a generation at a time and saves after each, and finishes it. A resumed run
gives the run directory an uninterrupted run gives (wall-clock fields apart), however
it was stopped, even by SIGKILL.

The run directory gets, after every generation, ``checkpoint.json`` and ``history.jsonl``;
``<species>.rule`` and ``collaboration.rule`` whenever a best-so-far set changed, every
:data:`RULES_EVERY` generations and at the end; ``curves.png`` at most every
:data:`CURVES_EVERY_S` seconds and at the end; ``config.json`` once, at the start
(docs/usage.md, "The run directory").
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rulelang.errors import ZeiglerError
from zeigler.coevolve.config import CoevolutionConfig
from zeigler.coevolve.coordinator import Coevolution
from zeigler.coevolve.output import history_lines, rule_file_text
from zeigler.coevolve.reports import CoevolutionReport
from zeigler.config import ZeiglerConfig, _from_json
from zeigler.rundir import LOCK_FILE, RunDirectory
from zeigler.species import COLLABORATION, SpeciesSpec

__all__ = [
    "CHECKPOINT_VERSION",
    "CONFIG_VERSION",
    "CURVES_EVERY_S",
    "RULES_EVERY",
    "WORKER_PRELOAD",
    "Run",
    "RunSpec",
    "check_new_directory",
    "checked_config",
    "sim_from_json",
    "sim_to_json",
    "warm_workers",
]

#: Format tag of the evolve command's configuration and checkpoint.
CONFIG_VERSION = "zeigler-evolve/1"
CHECKPOINT_VERSION = "zeigler-evolve-checkpoint/3"
#: curves.png is redrawn at most this often (wall seconds) while a run goes on, and at its end
CURVES_EVERY_S = 30.0
#: the rule files are rewritten when a best-so-far set changed, every RULES_EVERY
#: generations, and at the end (the checkpoint, written every generation, has it all)
RULES_EVERY = 10
#: modules local worker processes load before their first job (zeigler.parallel preload)
WORKER_PRELOAD = ("zeigler._preload",)
#: who holds a run's lock (``RunDirectory.lock``)
_NEW = "zeigler evolve"
_RESUME = "zeigler evolve --resume"


def sim_to_json(sim: Any) -> dict[str, Any]:
    """A ``robotsim.config.SimConfig`` as JSON (tuples as lists)."""
    return {
        f.name: list(v) if isinstance(v := getattr(sim, f.name), tuple) else v
        for f in dataclasses.fields(sim)
    }


def sim_from_json(d: Any) -> Any:
    """Inverse of :func:`sim_to_json`; unknown keys are errors (``zeigler.config``'s loader)."""
    from robotsim.config import SimConfig, SimConfigError

    if isinstance(d, dict):
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    try:
        return _from_json(SimConfig, d, "simulator configuration")
    except SimConfigError as e:
        raise ZeiglerError(f"the run's simulator configuration is invalid: {e}") from None


def checked_config(rd: RunDirectory) -> dict[str, Any]:
    """The run directory's ``config.json``, its version and every field checked
    (``zeigler.runcheck``) before anything is made from it."""
    from zeigler.runcheck import check_config

    cfg: dict[str, Any] = rd.config
    where = str(rd.run_file)
    if cfg.get("version") != CONFIG_VERSION:
        raise ZeiglerError(
            f"{where}: run made by another version ({cfg.get('version')!r}, "
            f"expected {CONFIG_VERSION!r})"
        )
    check_config(cfg, where)
    return cfg


@dataclass(frozen=True, slots=True)
class RunSpec:
    """What a run is made from, as ``config.json`` holds it.

    Attributes:
        species: the species, in command-line order.
        zeigler: every instance's configuration.
        coevolution: the coevolution's own parameters.
        seed: the run's seed.
        generations: the generations the run was started for (a resume may run more).
        sim: the simulator's configuration (``robotsim.config.SimConfig``).
    """

    species: tuple[SpeciesSpec, ...]
    zeigler: ZeiglerConfig
    coevolution: CoevolutionConfig
    seed: int
    generations: int
    sim: Any

    def to_json(self) -> dict[str, Any]:
        """``config.json``'s configuration (the seed files' text included)."""
        return {
            "version": CONFIG_VERSION,
            "species": [
                {"name": s.name, "task": s.task, "file": s.source, "text": s.text}
                for s in self.species
            ],
            "seed": self.seed,
            "generations": self.generations,
            "zeigler": self.zeigler.to_json(),
            "coevolution": self.coevolution.to_json(),
            "sim": sim_to_json(self.sim),
        }

    @classmethod
    def from_json(cls, cfg: Mapping[str, Any], where: str) -> RunSpec:
        """Inverse of :meth:`to_json`, for a configuration :func:`checked_config` passed;
        the species are parsed again from their stored text."""
        from zeigler.robot_schema import robot_schema
        from zeigler.species import parse_species

        schema = robot_schema()
        try:
            return cls(
                tuple(parse_species(s["text"], s["file"], schema) for s in cfg["species"]),
                ZeiglerConfig.from_json(cfg["zeigler"]),
                CoevolutionConfig.from_json(cfg["coevolution"]),
                int(cfg["seed"]),
                int(cfg["generations"]),
                sim_from_json(cfg["sim"]),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ZeiglerError(f"{where}: incomplete run configuration ({e!r})") from None
        except ZeiglerError as e:
            raise ZeiglerError(f"{where}: {e.format()}") from None

    def check_checkpoint(self, ck: dict[str, Any], where: Path) -> None:
        """The checkpoint agrees with this run (``zeigler.runcheck``), before any use of it."""
        from zeigler.robot_schema import robot_schema
        from zeigler.runcheck import RunFacts, check_checkpoint

        if ck.get("version") != CHECKPOINT_VERSION:
            raise ZeiglerError(
                f"{where}: not a checkpoint of this version (expected {CHECKPOINT_VERSION!r})"
            )
        facts = RunFacts(
            tuple(s.name for s in self.species),
            {s.name: s.seed.rules for s in self.species},
            self.seed,
            self.zeigler.to_json(),
            robot_schema(self.sim),
        )
        check_checkpoint(ck, facts, str(where))


def check_new_directory(path: Path) -> None:
    """``path`` can take a new run: absent, or an empty directory (a lock file apart)."""
    if path.exists() and not path.is_dir():
        raise ZeiglerError(f"{path}: is a file, not a directory; choose another --out")
    if path.exists() and any(p.name != LOCK_FILE for p in path.iterdir()):
        raise ZeiglerError(
            f"{path}: already exists and is not empty; choose another --out, "
            f"or continue a run with --resume {path}"
        )


def warm_workers(workers: int, scheduler: str | None, *, processes: bool = False) -> None:
    """Start local worker processes loading :data:`WORKER_PRELOAD` while a run is set up
    (nothing to do for threads, which share this process's)."""
    from zeigler.parallel import prepare_workers

    if workers > 1 and scheduler is None and processes:
        prepare_workers(WORKER_PRELOAD)


class _Curves:
    """Draws curves.png; without matplotlib it says so once and the run goes on."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.unavailable = False
        self.drawn = time.monotonic()  # the first picture after CURVES_EVERY_S

    def due(self) -> bool:
        return time.monotonic() - self.drawn >= CURVES_EVERY_S

    def draw(self, lines: list[dict[str, Any]]) -> None:
        from zeigler.curves import plot_curves

        self.drawn = time.monotonic()
        if self.unavailable:
            return
        try:
            plot_curves(lines, self.path / "curves.png", title=str(self.path.name))
        except ZeiglerError as e:
            self.unavailable = True
            print(f"warning: no curves.png: {e.message}", file=sys.stderr)


def _changed(report: CoevolutionReport) -> bool:
    """Some instance accepted a new best-so-far set in this step."""
    collab = report.collaboration
    return any(r.accepted for _, r in report.species) or (collab is not None and collab.accepted)


class Run:
    """One run: its :class:`RunSpec`, its :class:`~zeigler.rundir.RunDirectory` (held
    locked), its :class:`~zeigler.coevolve.Coevolution` and the history lines so far.

    Made by :meth:`new` or :meth:`resume`; :meth:`step` runs and saves a generation,
    :meth:`finish` runs the collaboration's last pending one and writes the rule files,
    :meth:`close` (or the ``with`` block) lets go of the directory and the workers.

    Attributes:
        spec: the run's configuration.
        directory: the run directory.
        coevolution: the coordinator.
        lines: every history line so far (``history.jsonl``).
        planned: the generations this run goes to.
    """

    def __init__(
        self,
        spec: RunSpec,
        directory: RunDirectory,
        coevolution: Coevolution,
        lines: list[dict[str, Any]],
        planned: int,
        held: ExitStack,
    ) -> None:
        self.spec = spec
        self.directory = directory
        self.coevolution = coevolution
        self.lines = lines
        self.planned = planned
        self._held = held
        self._curves = _Curves(directory.path)
        self._finished = False
        directory.write_in_background()  # the next generation computes while files are written

    # -- making one

    @classmethod
    def new(
        cls,
        path: str | Path,
        spec: RunSpec,
        *,
        workers: int = 1,
        scheduler: str | None = None,
        processes: bool = False,
    ) -> Run:
        """Start a run in ``path`` (absent or empty); ``config.json`` is written once the
        workers and the learners are there. ``workers`` > 1 without a ``scheduler`` are
        threads of this process, with every learner on its own thread (processes with
        ``processes``); the results are the same whatever the workers."""
        path = Path(path)
        check_new_directory(path)
        held = ExitStack()
        try:
            co = _coevolution(spec, held, None, workers, scheduler, processes)
            rd = RunDirectory.create(path, spec.to_json(), command=_NEW)
            held.callback(rd.close)
        except BaseException:
            held.close()
            raise
        return cls(spec, rd, co, [], spec.generations, held)

    @classmethod
    def resume(
        cls,
        path: str | Path,
        *,
        generations: int | None = None,
        check: Callable[[RunSpec, Path], None] | None = None,
        workers: int = 1,
        scheduler: str | None = None,
        processes: bool = False,
    ) -> Run:
        """Continue the run in ``path`` from its last checkpoint, to ``generations`` (default:
        the plan it last ran to). ``check(spec, path)`` sees the stored configuration
        before anything is loaded, and raises to refuse it.

        Raises:
            ZeiglerError: the directory, its configuration or its checkpoint is not a run
                this version continues, or ``generations`` is fewer than it has done.
        """
        held = ExitStack()
        rd = RunDirectory.open(path, writer=_RESUME)  # the one writer
        held.callback(rd.close)
        try:
            spec = RunSpec.from_json(checked_config(rd), str(rd.run_file))
            if check is not None:
                check(spec, rd.path)
            planned, state, lines = _saved(rd, spec, generations)
            co = _coevolution(spec, held, state, workers, scheduler, processes)
            if state is not None:
                from zeigler.runcheck import check_restored

                check_restored(co, str(rd.checkpoint_file))
        except BaseException:
            held.close()
            raise
        return cls(spec, rd, co, lines, planned, held)

    # -- running it

    @property
    def generation(self) -> int:
        """Generations done."""
        return self.coevolution.generation

    @property
    def done(self) -> bool:
        """The plan is done."""
        return self.generation >= self.planned

    def step(self) -> CoevolutionReport:
        """One generation, saved (the checkpoint, the history; rule files and curves when due)."""
        report = self.coevolution.step()
        self.lines.extend(history_lines(report))
        self.save()
        if _changed(report) or self.generation % RULES_EVERY == 0:
            self.write_rule_files()
        if self._curves.due():
            self._curves.draw(self.lines)
        return report

    def finish(self) -> CoevolutionReport | None:
        """Run the collaboration's pending generation (it is one behind), save, and write the
        rule files; returns its report (None if there is none)."""
        last = self.coevolution.finish()
        if last is not None:
            self.lines.extend(history_lines(last))
            self.save()
        if self.lines:  # the state the last checkpoint holds
            self.write_rule_files()
        self._finished = True
        return last

    def save(self) -> None:
        """The checkpoint: the whole coevolution state, every history line so far, and the
        generations this run goes to (a resume may extend the first plan)."""
        self.directory.save_checkpoint(
            {
                "version": CHECKPOINT_VERSION,
                "coevolution": self.coevolution.state_dict(fragments=True),
                "history_lines": self.lines,
                "planned_generations": self.planned,
            }
        )

    def write_rule_files(self) -> None:
        """``<species>.rule`` and ``collaboration.rule``: best-so-far sets with statistics."""
        co = self.coevolution
        for s in self.spec.species:
            self.directory.write_rule_file(
                f"{s.name}.rule", rule_file_text(s.name, co.species[s.name])
            )
        if co.collaboration is not None:
            text = rule_file_text(COLLABORATION, co.collaboration, provenance=co.provenance)
            self.directory.write_rule_file(f"{COLLABORATION}.rule", text)

    def close(self) -> None:
        """Every file written and the lock given up; after :meth:`finish`, the last
        ``curves.png``; then the workers stopped."""
        try:
            self.directory.close()
            if self._finished and self.lines:
                self._curves.draw(self.lines)
        finally:
            self._held.close()

    def __enter__(self) -> Run:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _saved(
    rd: RunDirectory, spec: RunSpec, generations: int | None
) -> tuple[int, dict[str, Any] | None, list[dict[str, Any]]]:
    """The plan, the coordinator's saved state and the history lines of a run to resume
    (no state before its first checkpoint)."""
    planned = spec.generations if generations is None else generations
    if not rd.has_checkpoint():
        return planned, None, []
    ck = rd.load_checkpoint(lambda ck: spec.check_checkpoint(ck, rd.checkpoint_file))
    state: dict[str, Any] = ck["coevolution"]
    done = int(state["generation"])
    if generations is None:  # the plan, as a resume may have extended it
        planned = max(planned, int(ck.get("planned_generations", 0)))
    elif generations < done:
        raise ZeiglerError(
            f"--generations {generations}: the run in {rd.path} has done {done} "
            f"generations already; give more than {done} to continue it"
        )
    return planned, state, list(ck["history_lines"])


def _coevolution(
    spec: RunSpec,
    held: ExitStack,
    state: Mapping[str, Any] | None,
    workers: int,
    scheduler: str | None,
    processes: bool,
) -> Coevolution:
    """The executor (kept open by ``held``: ``workers`` threads, or processes with
    ``processes``, or a dask ``scheduler``), one robot task per task in use, the state
    collector of two or more species, and the coordinator, new or from ``state``; with
    worker threads the learners run concurrently."""
    from zeigler.coevolve.collect import RobotStateCollector
    from zeigler.parallel import make_executor
    from zeigler.robot_task import RobotTask

    pool = held.enter_context(
        make_executor(workers, scheduler, threads=not processes, preload=WORKER_PRELOAD)
    )
    executor = None if pool.kind == "serial" else pool
    several = len(spec.species) > 1
    names: Iterable[str] = {s.task for s in spec.species} | ({"combined"} if several else set())
    tasks = {t: RobotTask(t, spec.sim, executor=executor) for t in sorted(names)}
    collector = RobotStateCollector(spec.sim, executor=executor) if several else None
    args = (spec.species, tasks, spec.zeigler, spec.coevolution, spec.seed, collector)
    concurrent = pool.kind == "threads"
    if state is None:
        return Coevolution(*args, concurrent=concurrent)
    return Coevolution.from_state_dict(state, *args, concurrent=concurrent)
