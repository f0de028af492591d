"""Species of a coevolution: a named seed rule file and its task (SPEC §6, dissertation 3.4.4).

A seed file names its species and task in its header (``species avoid``,
``task avoid``); a file without a ``species`` line is named after its file
stem. Each species evolves in its own Zeigler instance; the best-so-far set
of that instance is its *representative* in the merge (:mod:`zeigler.merge`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from rulelang.ast import Rule, RuleSet
from rulelang.errors import ZeiglerError
from rulelang.schema import Schema
from zeigler.merge import Representative, rule_key

if TYPE_CHECKING:
    from zeigler.evolve import Zeigler

__all__ = [
    "COLLABORATION",
    "SPECIES_TASKS",
    "SpeciesSpec",
    "load_species",
    "parse_species",
    "representative",
]

#: The name of the collaboration's own Zeigler instance (and its rule file).
COLLABORATION = "collaboration"
#: Tasks a species can be seeded for; the collaboration's task is ``combined``.
SPECIES_TASKS = ("avoid", "track", "combined")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


@dataclass(frozen=True, slots=True)
class SpeciesSpec:
    """One species: its name, task, seed rules and the seed file's text (for config.json)."""

    name: str
    task: str
    seed: RuleSet
    text: str
    source: str


def parse_species(text: str, source: str, schema: Schema) -> SpeciesSpec:
    """Parse one seed file's text into a species.

    Raises:
        ZeiglerError: the text is not a valid rule file, or its header names no
            known task or an unusable species name.
    """
    from rulelang.loading import parse_source

    rules = parse_source(text, file=source, schema=schema)
    name = rules.header.species or Path(source).stem
    if not _NAME.match(name):
        raise ZeiglerError(
            f"{source}: species name {name!r} is not a plain name "
            "(letters, digits, '_' or '-'; add a `species NAME` header)"
        )
    if name == COLLABORATION:
        raise ZeiglerError(f"{source}: the species name {COLLABORATION!r} is reserved")
    task = rules.header.task
    if task is None:
        raise ZeiglerError(
            f"{source}: no `task` header; start the file with e.g. `task avoid` "
            f"(one of {', '.join(SPECIES_TASKS)})"
        )
    if task not in SPECIES_TASKS:
        raise ZeiglerError(
            f"{source}: unknown task {task!r}; expected one of {', '.join(SPECIES_TASKS)}"
        )
    return SpeciesSpec(name, task, rules, text, source)


def load_species(paths: Sequence[str | Path], schema: Schema) -> tuple[SpeciesSpec, ...]:
    """Read and parse the seed files, one species per file, names distinct.

    Raises:
        ZeiglerError: a file is missing or unreadable, invalid, or two files
            define the same species.
    """
    from rulelang.parser import read_text

    out: list[SpeciesSpec] = []
    for p in paths:
        out.append(parse_species(read_text(p), str(p), schema))
    seen: dict[str, str] = {}
    for s in out:
        if s.name in seen:
            raise ZeiglerError(
                f"{s.source}: species {s.name!r} is already defined by {seen[s.name]}; "
                "give each seed file its own `species NAME` header"
            )
        seen[s.name] = s.source
    return tuple(out)


def representative(name: str, z: Zeigler) -> Representative:
    """A species' representative: its best-so-far set keyed by master rule ids.

    The keys come from the newest history entry when it matches the best set,
    otherwise by looking each rule up in the master set (``-1``: no longer there,
    so no feedback reaches it). Fitness is the best-so-far CR on the 0..1 scale.
    """
    rules: tuple[Rule, ...] = z.best.rules
    keys: tuple[int, ...] | None = None
    entries = z.history.entries
    if entries and len(entries[-1].rule_ids) == len(rules) and entries[-1].rules == rules:
        keys = tuple(entries[-1].rule_ids)
    if keys is None:
        by_key: dict[tuple[object, ...], int] = {}
        for e in z.master:
            by_key.setdefault(rule_key(e.rule), e.rule_id)
        keys = tuple(by_key.get(rule_key(r), -1) for r in rules)
    return Representative(name, rules, keys, max(0.0, float(z.best_cr)) / 100.0)
