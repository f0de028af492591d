"""`zeigler evolve`: evolve species from seed rule files, with their collaboration (design.md §6).

The options become a :class:`zeigler.run.RunSpec` (or must agree with the one a resumed
run holds); :class:`zeigler.run.Run` runs it and keeps the run directory. This module
adds the progress display, Ctrl-C / SIGTERM (stop after the generation, everything
saved) and the summary.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from rulelang.errors import ZeiglerError
from zeigler.cli._args import positive, whole_number
from zeigler.runcheck import (
    MAX_EPISODES,
    MAX_GENERATIONS,
    MAX_POPULATION,
    MAX_PROBLEMS,
    MAX_SEED,
)

if TYPE_CHECKING:
    from zeigler.run import Run, RunSpec

#: ``zeigler show`` checks a run directory with these, as a resume does
__all__ = ["add_arguments", "run"]

HELP = "evolve species from seed rule files (one Zeigler each) and their merged collaboration"

#: Generations of the default, short experiment (a few minutes on 2 cores); the
#: dissertation's NO_OF_GENERATION is 800 (``--generations 800``).
DEFAULT_GENERATIONS = 100
#: Generations of the racing learner's default run: a generation races many candidates,
#: and 30 of them with the shipped seeds take about three minutes on two cores
#: (docs/results.md).
DEFAULT_RACING_GENERATIONS = 30
DEFAULT_SEED = 1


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
        "--workers",
        type=positive,
        help="workers: threads of this process (default: the cores it may use), with "
        "--processes local processes, with --scheduler dask workers; the results do not "
        "depend on them",
    )
    parser.add_argument(
        "--processes",
        action="store_true",
        help="local workers are processes instead of threads (slower on one machine: "
        "docs/scaling.md)",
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
        from zeigler.coevolve.config import coevolution_zeigler_config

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


def _new_spec(args: argparse.Namespace) -> tuple[RunSpec, Path]:
    """The run the options describe, and its directory."""
    from robotsim.config import SimConfig
    from zeigler.coevolve.config import CoevolutionConfig
    from zeigler.robot_schema import robot_schema
    from zeigler.run import RunSpec, check_new_directory
    from zeigler.species import load_species

    if not args.files:
        raise ZeiglerError("zeigler evolve: give one seed rule file per species (or --resume DIR)")
    species = tuple(load_species(args.files, robot_schema()))
    zcfg = _zeigler_config(args)
    seed = DEFAULT_SEED if args.seed is None else args.seed
    default = DEFAULT_RACING_GENERATIONS if zcfg.model == "racing" else DEFAULT_GENERATIONS
    generations = default if args.generations is None else args.generations
    out = Path(args.out) if args.out else Path("runs") / datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    check_new_directory(out)
    return RunSpec(species, zcfg, CoevolutionConfig(), seed, generations, SimConfig()), out


def _agree(args: argparse.Namespace, stored: RunSpec, path: Path) -> None:
    """Seed files and options given with ``--resume`` agree with the run's."""
    from zeigler.config import ZeiglerConfig
    from zeigler.robot_schema import robot_schema
    from zeigler.species import load_species

    if args.files:
        given = load_species(args.files, robot_schema())
        if [(s.name, s.task, s.seed) for s in given] != [
            (s.name, s.task, s.seed) for s in stored.species
        ]:
            raise ZeiglerError(
                f"the seed files given do not agree with the run in {path} (its species: "
                + ", ".join(f"{s.name} from {s.source}" for s in stored.species)
                + "); give the same files, or none"
            )
    zcfg = stored.zeigler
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
                f"--{opt} {getattr(args, opt)} does not agree with the run in {path} "
                f"({key} = {mine.get(key, defaults[key])})"
            )
    if args.seed is not None and args.seed != stored.seed:
        raise ZeiglerError(
            f"--seed {args.seed} does not agree with the run in {path} (seed {stored.seed})"
        )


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


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def run(args: argparse.Namespace) -> int:
    from zeigler.cli._kernels import prepare_kernels
    from zeigler.parallel import usable_cores
    from zeigler.run import Run, warm_workers

    if args.workers is None:
        args.workers = usable_cores() if args.scheduler is None else 1
    warm_workers(args.workers, args.scheduler, processes=args.processes)  # while it is set up
    if args.resume:
        if args.out is not None:
            raise ZeiglerError("--out and --resume cannot be used together")
        r = Run.resume(
            args.resume,
            generations=args.generations,
            check=lambda spec, path: _agree(args, spec, path),
            workers=args.workers,
            scheduler=args.scheduler,
            processes=args.processes,
        )
    else:
        spec, out = _new_spec(args)
        r = Run.new(
            out, spec, workers=args.workers, scheduler=args.scheduler, processes=args.processes
        )
    with r:
        prepare_kernels()  # a first compilation is said before the display starts
        stop = _evolve(r, quiet=args.quiet)
    return _summary(r, stop)


def _evolve(r: Run, *, quiet: bool) -> _Stop:
    """Step the run to its plan, or until a first Ctrl-C / SIGTERM, showing its progress;
    then finish it."""
    from zeigler.display import make_display

    stop = _Stop()
    display = make_display(quiet=quiet)
    stop.on_request = lambda name: display.message(
        f"{name}: stopping after this generation (again to abort at once)"
    )
    with _sigint(stop):
        display.start(r.generation, r.planned)
        try:
            while not r.done and not stop.requested:
                display.update(r.step())
            last = r.finish()  # the collaboration's generation that is one behind
            if last is not None:
                display.update(last)
        finally:
            display.stop()
    return stop


def _summary(r: Run, stop: _Stop) -> int:
    """What the run did and where it is; 128 + the signal's number when it was stopped."""
    from zeigler.species import COLLABORATION

    path, co = r.directory.path, r.coevolution
    out = sys.stdout
    if stop.requested and not r.done:
        out.write(
            f"{STOP_SIGNALS.get(stop.signum, stop.signum.name)}: stopped after generation "
            f"{r.generation} of {r.planned}; everything is saved in {path}; "
            f"continue with: zeigler evolve --resume {path}\n"
        )
        return 128 + int(stop.signum)
    out.write(f"{path}: {_count(r.generation, 'generation')}\n")
    instances = [*co.species.items()]
    if co.collaboration is not None:
        instances.append((COLLABORATION, co.collaboration))
    for name, z in instances:
        out.write(
            f"  {name}: best-so-far CR {z.best_cr:.1f} ({_count(len(z.best.rules), 'rule')})\n"
        )
    out.write(_next_steps(path, r.spec.species, co.collaboration is not None))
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
