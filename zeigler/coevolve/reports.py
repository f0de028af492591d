"""What one coevolution generation reports (docs/design.md §6): each instance's
:class:`zeigler.report.GenerationReport`, the merge, the feedback, and their history lines."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from zeigler.report import GenerationReport

__all__ = ["CoevolutionReport", "MergeReport", "report_line"]


@dataclass(frozen=True, slots=True)
class MergeReport:
    """What a re-merge produced: merged rules by kind, states seen, rules injected."""

    rules: int
    states: int
    silent: int
    kinds: tuple[tuple[str, int], ...]
    injected: int
    steps: int = 0  # robot-steps the merge ran (fitness alone, states together)

    def to_json(self) -> dict[str, Any]:
        return {
            "rules": self.rules,
            "states": self.states,
            "silent": self.silent,
            "kinds": [list(k) for k in self.kinds],
            "injected": self.injected,
            "steps": self.steps,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> MergeReport:
        kinds = tuple((str(k), int(n)) for k, n in d["kinds"])
        return cls(
            int(d["rules"]),
            int(d["states"]),
            int(d["silent"]),
            kinds,
            int(d["injected"]),
            int(d.get("steps", 0)),
        )


@dataclass(frozen=True, slots=True)
class CoevolutionReport:
    """One coevolution generation: each species' report, the collaboration's, merge, feedback."""

    generation: int
    species: tuple[tuple[str, GenerationReport], ...]
    collaboration: GenerationReport | None
    merge: MergeReport | None
    feedback: float
    wall_s: Mapping[str, float] = dataclasses.field(default_factory=dict)


def report_line(
    name: str, report: GenerationReport, extra: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """One history.jsonl line: the species name and every GenerationReport field as JSON."""
    line: dict[str, Any] = {"species": name}
    for f in dataclasses.fields(report):
        line[f.name] = _jsonable(getattr(report, f.name))
    if extra:
        line.update(extra)
    return line


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return v
