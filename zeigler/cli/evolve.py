"""`zeigler evolve`: evolve species from seed rule files, with their collaboration (design.md §6).

The run directory gets, after every generation, ``checkpoint.json`` (atomic) and
``history.jsonl``; ``<species>.rule`` (each species' best-so-far set) and
``collaboration.rule`` (two or more species) whenever a best-so-far set changed,
every 10 generations and at the end; ``curves.png`` at most every 30 s and at the
end; the run's configuration once, at the start.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType
from typing import Any

from rulelang.errors import ZeiglerError
from zeigler.cli._args import positive, whole_number
from zeigler.runcheck import (
    MAX_EPISODES,
    MAX_GENERATIONS,
    MAX_POPULATION,
    MAX_PROBLEMS,
    MAX_SEED,
)

HELP = "evolve species from seed rule files (one Zeigler each) and their merged collaboration"

#: Generations of the default, short experiment (a few minutes on 2 cores); the
#: dissertation's NO_OF_GENERATION is 800 (``--generations 800``).
DEFAULT_GENERATIONS = 100
#: Generations of the racing learner's default run: a generation races many candidates,
#: and 30 of them with the shipped seeds take about three minutes on two cores
#: (docs/results.md).
DEFAULT_RACING_GENERATIONS = 30
DEFAULT_SEED = 1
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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from zeigler.config import ZeiglerConfig

    base = ZeiglerConfig()
    parser.add_argument("files", nargs="*", metavar="FILE", help="seed rule files, one per species")
    parser.add_argument(
        "--generations",
        type=whole_number(1, MAX_GENERATIONS),
        help=f"generations to run in all (default {DEFAULT_RACING_GENERATIONS} racing, "
        f"{DEFAULT_GENERATIONS} for the dissertation's models; the dissertation ran 800)",
    )
    parser.add_argument(
        "--population",
        type=whole_number(1, MAX_POPULATION),
        help=f"first master set size (default {base.max_population}, MAX_POPULATION)",
    )
    rc = base.racing
    parser.add_argument(
        "--problems",
        type=whole_number(1, MAX_PROBLEMS),
        help="racing: problems of the screening pool (default "
        f"{rc.screen_problems}); the dissertation's models: training problems per "
        f"generation (default {base.problems})",
    )
    parser.add_argument(
        "--retest",
        type=whole_number(0, MAX_PROBLEMS),
        help="racing: problems of the confirmation pool (default "
        f"{rc.confirm_problems}); the dissertation's models: re-test problems of a new "
        f"best-so-far (default {base.retest_problems})",
    )
    parser.add_argument(
        "--episodes",
        type=whole_number(1, MAX_EPISODES),
        help=f"racing: episodes a generation's race may run (default {rc.episodes})",
    )
    parser.add_argument(
        "--seed", type=whole_number(0, MAX_SEED), help=f"the run's seed (default {DEFAULT_SEED})"
    )
    parser.add_argument(
        "--workers", type=positive, default=1, help="local worker processes (default 1)"
    )
    parser.add_argument(
        "--scheduler", metavar="ADDR|local", help="a dask scheduler address, or 'local'"
    )
    parser.add_argument(
        "--model",
        choices=["racing", "original", "modified"],
        help="the learner: racing (default; docs/design.md) or the dissertation's "
        "original / modified model",
    )
    parser.add_argument("--out", metavar="DIR", help="run directory (default runs/<UTC time>)")
    parser.add_argument("--resume", metavar="DIR", help="continue the run in DIR")
    parser.add_argument(
        "--quiet", action="store_true", help="no progress display, only the final summary"
    )


# -- configuration ---------------------------------------------------------------------------


def _zeigler_config(args: argparse.Namespace) -> Any:
    from zeigler.config import ZeiglerConfig

    base = ZeiglerConfig()
    changes: dict[str, Any] = {}
    model = base.model if args.model is None else args.model
    changes["model"] = model
    if args.population is not None:
        changes["max_population"] = args.population
        if args.population < base.problem_space_size:
            changes["problem_space_size"] = args.population
    if model == "racing":
        if args.episodes is not None or args.problems is not None or args.retest is not None:
            changes["racing"] = _racing_config(base.racing, args)
    else:
        if args.episodes is not None:
            raise ZeiglerError(f"--episodes is the racing learner's; --model {model} has none")
        if args.problems is not None:
            changes["problems"] = args.problems
        if args.retest is not None:
            changes["retest_problems"] = args.retest
    cfg = base.replace(**changes)
    if len(args.files) > 1 and cfg.model != "racing":  # the thesis loop searches around
        from zeigler.coevolve import coevolution_zeigler_config

        cfg = coevolution_zeigler_config(cfg)
    return cfg


def _racing_config(rc: Any, args: argparse.Namespace) -> Any:
    """The racing configuration with the pools and budget the options give; fresh
    problems per generation shrink to fit smaller pools."""
    screen = rc.screen_problems if args.problems is None else args.problems
    confirm = rc.confirm_problems if args.retest is None else max(1, args.retest)
    return dataclasses.replace(
        rc,
        screen_problems=screen,
        confirm_problems=confirm,
        start_problems=None
        if rc.start_problems is None
        else min(rc.start_problems, screen + confirm),
        episodes=rc.episodes if args.episodes is None else args.episodes,
    )


def _sim_to_json(sim: Any) -> dict[str, Any]:
    return {
        f.name: list(v) if isinstance(v := getattr(sim, f.name), tuple) else v
        for f in dataclasses.fields(sim)
    }


def _sim_from_json(d: Any) -> Any:
    from robotsim.config import SimConfig, SimConfigError

    if not isinstance(d, dict):
        raise ZeiglerError("the run's simulator configuration is not an object")
    known = {f.name for f in dataclasses.fields(SimConfig)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ZeiglerError(
            "the run's simulator configuration has unknown keys: " + ", ".join(unknown)
        )
    try:
        fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return SimConfig(**fields)
    except (SimConfigError, TypeError) as e:
        raise ZeiglerError(f"the run's simulator configuration is invalid: {e}") from None


def _run_config(
    species: Any, zcfg: Any, coevo: Any, seed: int, generations: int, sim: Any
) -> dict[str, Any]:
    return {
        "version": CONFIG_VERSION,
        "species": [
            {"name": s.name, "task": s.task, "file": s.source, "text": s.text} for s in species
        ],
        "seed": seed,
        "generations": generations,
        "zeigler": zcfg.to_json(),
        "coevolution": coevo.to_json(),
        "sim": _sim_to_json(sim),
    }


@dataclasses.dataclass(slots=True)
class _Run:
    rd: Any
    species: tuple[Any, ...]
    zcfg: Any
    coevo: Any
    seed: int
    generations: int
    sim: Any
    resumed: bool


def _new_run(args: argparse.Namespace) -> _Run:
    from robotsim.config import SimConfig
    from zeigler.coevolve import CoevolutionConfig
    from zeigler.robot_schema import robot_schema
    from zeigler.rundir import LOCK_FILE, RunDirectory
    from zeigler.species import load_species

    if not args.files:
        raise ZeiglerError("zeigler evolve: give one seed rule file per species (or --resume DIR)")
    species = load_species(args.files, robot_schema())
    zcfg = _zeigler_config(args)
    coevo = CoevolutionConfig()
    seed = DEFAULT_SEED if args.seed is None else args.seed
    default = DEFAULT_RACING_GENERATIONS if zcfg.model == "racing" else DEFAULT_GENERATIONS
    generations = default if args.generations is None else args.generations
    sim = SimConfig()
    out = Path(args.out) if args.out else Path("runs") / datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise ZeiglerError(f"{out}: is a file, not a directory; choose another --out")
    if out.exists() and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise ZeiglerError(
            f"{out}: already exists and is not empty; choose another --out, "
            f"or continue a run with --resume {out}"
        )
    return _Run(RunDirectory(out), species, zcfg, coevo, seed, generations, sim, False)


def checked_config(rd: Any) -> dict[str, Any]:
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


def _resumed_run(args: argparse.Namespace, held: ExitStack) -> _Run:
    from zeigler.coevolve import CoevolutionConfig
    from zeigler.config import ZeiglerConfig
    from zeigler.robot_schema import robot_schema
    from zeigler.rundir import RunDirectory
    from zeigler.species import load_species, parse_species

    if args.out is not None:
        raise ZeiglerError("--out and --resume cannot be used together")
    rd = RunDirectory.open(args.resume, writer="zeigler evolve --resume")  # the one writer
    held.callback(rd.close)
    cfg = checked_config(rd)
    where = str(rd.run_file)
    schema = robot_schema()
    try:
        stored = tuple(parse_species(s["text"], s["file"], schema) for s in cfg["species"])
        zcfg = ZeiglerConfig.from_json(cfg["zeigler"])
        coevo = CoevolutionConfig.from_json(cfg["coevolution"])
        seed = int(cfg["seed"])
        generations = int(cfg["generations"])
        sim = _sim_from_json(cfg["sim"])
    except (KeyError, TypeError, ValueError) as e:
        raise ZeiglerError(f"{where}: incomplete run configuration ({e!r})") from None
    except ZeiglerError as e:
        raise ZeiglerError(f"{where}: {e.format()}") from None
    if args.files:
        given = load_species(args.files, schema)
        if [(s.name, s.task, s.seed) for s in given] != [(s.name, s.task, s.seed) for s in stored]:
            raise ZeiglerError(
                f"the seed files given do not agree with the run in {rd.path} (its species: "
                + ", ".join(f"{s.name} from {s.source}" for s in stored)
                + "); give the same files, or none"
            )
    if args.model is None:  # the options are read as the run's model reads them
        args = argparse.Namespace(**{**vars(args), "model": zcfg.model})
    wanted = _zeigler_config(args).to_json()
    defaults = ZeiglerConfig().to_json()
    mine = zcfg.to_json()
    for opt, key in (
        ("population", "max_population"),
        ("problems", "problems"),
        ("retest", "retest_problems"),
        ("episodes", "racing"),
        ("model", "model"),
    ):
        if opt in ("problems", "retest") and zcfg.model == "racing":
            key = "racing"
        if getattr(args, opt) is not None and wanted[key] != mine[key]:
            raise ZeiglerError(
                f"--{opt} {getattr(args, opt)} does not agree with the run in {rd.path} "
                f"({key} = {mine.get(key, defaults[key])})"
            )
    if args.seed is not None and args.seed != seed:
        raise ZeiglerError(
            f"--seed {args.seed} does not agree with the run in {rd.path} (seed {seed})"
        )
    if args.generations is not None:
        generations = args.generations
    return _Run(rd, stored, zcfg, coevo, seed, generations, sim, True)


def _check_checkpoint(ck: dict[str, Any], r: _Run, where: Path) -> None:
    """The checkpoint agrees with the run (zeigler.runcheck), before anything is done with it."""
    from zeigler.robot_schema import robot_schema
    from zeigler.runcheck import RunFacts, check_checkpoint

    if ck.get("version") != CHECKPOINT_VERSION:
        raise ZeiglerError(
            f"{where}: not a checkpoint of this version (expected {CHECKPOINT_VERSION!r})"
        )
    facts = RunFacts(
        tuple(s.name for s in r.species),
        {s.name: s.seed.rules for s in r.species},
        r.seed,
        r.zcfg.to_json(),
        robot_schema(r.sim),
    )
    check_checkpoint(ck, facts, str(where))


# -- the loop --------------------------------------------------------------------------------


#: Signals that stop a run after its generation, everything saved (a second one aborts).
STOP_SIGNALS = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}


class _Stop:
    """SIGINT and SIGTERM handler: the first asks to stop after this generation, the
    second aborts."""

    def __init__(self) -> None:
        self.requested = False
        self.signum = signal.SIGINT
        self.on_request: Any = None

    def handler(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.signum = signal.Signals(signum)
        if self.on_request is not None:
            self.on_request(STOP_SIGNALS.get(self.signum, self.signum.name))


@contextmanager
def _sigint(stop: _Stop) -> Iterator[None]:
    olds = {}
    try:
        for sig in STOP_SIGNALS:
            olds[sig] = signal.signal(sig, stop.handler)
    except ValueError:  # not the main thread: no handler, the signals behave as usual
        pass
    try:
        yield
    finally:
        for sig, old in olds.items():
            signal.signal(sig, old)


class _Curves:
    """Draws curves.png; without matplotlib it says so once and the run goes on."""

    def __init__(self, where: Callable[[], Path]) -> None:
        self.where = where
        self.unavailable = False
        self.drawn = time.monotonic()  # the first picture after CURVES_EVERY_S

    def draw(self, lines: list[dict[str, Any]]) -> None:
        from zeigler.curves import plot_curves

        self.drawn = time.monotonic()
        if self.unavailable:
            return
        path = self.where()
        try:
            plot_curves(lines, path / "curves.png", title=str(path.name))
        except ZeiglerError as e:
            self.unavailable = True
            print(f"warning: no curves.png: {e.message}", file=sys.stderr)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _save(rd: Any, co: Any, lines: list[dict[str, Any]], planned: int) -> None:
    """The checkpoint: the whole coevolution state, every history line so far, and the
    generations this invocation runs to (a resume may extend the run's first plan)."""
    rd.save_checkpoint(
        {
            "version": CHECKPOINT_VERSION,
            "coevolution": co.state_dict(fragments=True),
            "history_lines": lines,
            "planned_generations": planned,
        }
    )


def _write_rule_files(rd: Any, co: Any, names: list[str]) -> None:
    """``<species>.rule`` and ``collaboration.rule``: best-so-far sets with statistics."""
    from zeigler.coevolve import rule_file_text
    from zeigler.species import COLLABORATION

    for name in names:
        rd.write_rule_file(f"{name}.rule", rule_file_text(name, co.species[name]))
    if co.collaboration is not None:
        rd.write_rule_file(
            f"{COLLABORATION}.rule",
            rule_file_text(COLLABORATION, co.collaboration, provenance=co.provenance),
        )


def run(args: argparse.Namespace) -> int:
    with ExitStack() as held:  # the run directory's lock, given up however the command ends
        return _evolve(args, held)


def _evolve(args: argparse.Namespace, held: ExitStack) -> int:
    from zeigler.cli._kernels import prepare_kernels
    from zeigler.coevolve import (
        Coevolution,
        RobotStateCollector,
        history_lines,
    )
    from zeigler.display import make_display
    from zeigler.parallel import make_executor, prepare_workers
    from zeigler.robot_task import RobotTask
    from zeigler.runcheck import check_restored
    from zeigler.rundir import RunDirectory
    from zeigler.species import COLLABORATION

    if args.workers > 1 and args.scheduler is None:
        prepare_workers(WORKER_PRELOAD)  # warm workers while the run is set up
    r = _resumed_run(args, held) if args.resume else _new_run(args)
    rd = r.rd
    lines: list[dict[str, Any]] = []
    state: dict[str, Any] | None = None
    if r.resumed and rd.has_checkpoint():
        ck = rd.load_checkpoint(lambda ck: _check_checkpoint(ck, r, rd.checkpoint_file))
        state = ck["coevolution"]
        lines = list(ck["history_lines"])
        done = int(state["generation"])
        if args.generations is None:  # the plan, as a resume may have extended it
            r.generations = max(r.generations, int(ck.get("planned_generations", 0)))
        elif args.generations < done:
            raise ZeiglerError(
                f"--generations {args.generations}: the run in {rd.path} has done {done} "
                f"generations already; give more than {done} to continue it"
            )
    task_names = {s.task for s in r.species} | ({"combined"} if len(r.species) > 1 else set())
    stop = _Stop()
    curves = _Curves(lambda: rd.path)
    with make_executor(args.workers, args.scheduler, preload=WORKER_PRELOAD) as pool:
        executor = None if pool.kind == "serial" else pool
        tasks = {t: RobotTask(t, r.sim, executor=executor) for t in sorted(task_names)}
        collector = RobotStateCollector(r.sim, executor=executor) if len(r.species) > 1 else None
        if state is None:
            co = Coevolution(r.species, tasks, r.zcfg, r.coevo, r.seed, collector)
        else:
            co = Coevolution.from_state_dict(
                state, r.species, tasks, r.zcfg, r.coevo, r.seed, collector
            )
            check_restored(co, str(rd.checkpoint_file))
        if not r.resumed:  # created only once the workers and the species are there
            rd = RunDirectory.create(
                rd.path,
                _run_config(r.species, r.zcfg, r.coevo, r.seed, r.generations, r.sim),
                command="zeigler evolve",
            )
            held.callback(rd.close)
        rd.write_in_background()  # the next generation computes while files are written
        prepare_kernels()  # a first compilation is said before the display starts
        display = make_display(quiet=args.quiet)
        stop.on_request = lambda name: display.message(
            f"{name}: stopping after this generation (again to abort at once)"
        )
        names = [s.name for s in r.species]
        with _sigint(stop):
            display.start(co.generation, r.generations)
            try:
                while co.generation < r.generations and not stop.requested:
                    report = co.step()
                    lines.extend(history_lines(report))
                    _save(rd, co, lines, r.generations)
                    changed = any(rep.accepted for _, rep in report.species) or (
                        report.collaboration is not None and report.collaboration.accepted
                    )
                    if changed or co.generation % RULES_EVERY == 0:
                        _write_rule_files(rd, co, names)
                    if time.monotonic() - curves.drawn >= CURVES_EVERY_S:
                        curves.draw(lines)
                    display.update(report)
                last = co.finish()  # the collaboration's generation that is one behind
                if last is not None:
                    lines.extend(history_lines(last))
                    _save(rd, co, lines, r.generations)
                    display.update(last)
                if lines:  # the state the last checkpoint holds
                    _write_rule_files(rd, co, names)
            finally:
                display.stop()
                rd.close()  # everything submitted is on disk before curves and the summary
        if lines:
            curves.draw(lines)
    out = sys.stdout
    if stop.requested and co.generation < r.generations:
        out.write(
            f"{STOP_SIGNALS.get(stop.signum, stop.signum.name)}: stopped after generation "
            f"{co.generation} of {r.generations}; everything is saved in {rd.path}; "
            f"continue with: zeigler evolve --resume {rd.path}\n"
        )
        return 128 + int(stop.signum)
    out.write(f"{rd.path}: {_count(co.generation, 'generation')}\n")
    for name, z in co.species.items():
        out.write(
            f"  {name}: best-so-far CR {z.best_cr:.1f} ({_count(len(z.best.rules), 'rule')})\n"
        )
    if co.collaboration is not None:
        c = co.collaboration
        out.write(
            f"  {COLLABORATION}: best-so-far CR {c.best_cr:.1f} "
            f"({_count(len(c.best.rules), 'rule')})\n"
        )
    out.write(_next_steps(rd.path, r.species, co.collaboration is not None))
    return 0


def _next_steps(path: Path, species: Sequence[Any], collaboration: bool) -> str:
    """What the numbers mean, where the result is, and the commands a user runs next."""
    from zeigler.species import COLLABORATION

    first = species[0]
    name, task = (COLLABORATION, "combined") if collaboration else (first.name, first.task)
    result = Path(path) / f"{name}.rule"
    return (
        "CR: a rule set's mean credit on its own problems, 0..100 (100: every one solved).\n"
        f"The evolved rules: {result} (history.jsonl, curves.png beside it).\n"
        f"Next: zeigler show {path}\n"
        f"      zeigler compare {path} baseline:reactive --task {task} --maps 1000\n"
    )
