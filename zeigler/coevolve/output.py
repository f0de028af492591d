"""What a run directory shows of a coevolution (docs/usage.md, "The run directory"): the
best-so-far sets as rule files, with R0 as fallback rules, and the history lines."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from rulelang.ast import Rule
from zeigler.coevolve.reports import CoevolutionReport, report_line
from zeigler.merge import Source, rule_key
from zeigler.species import COLLABORATION

if TYPE_CHECKING:
    from zeigler.evolve import Zeigler

__all__ = ["fallback_rules", "history_lines", "rule_file_text"]


def fallback_rules(best: Sequence[Rule], r0: Sequence[Rule]) -> tuple[Rule, ...]:
    """R0 as rules to append to ``best`` so the file alone acts as ``best`` did with R0.

    In training a frozen state runs the subtask with R0 before covering (docs/design.md §3);
    ``zeigler run`` evaluates a file with R0 = the file itself, so a set that
    relied on R0 would cover with random actions instead. Appended at strength 0
    after every rule of ``best`` (strengths are >= 0 and ties go to the earlier
    rule), in R0's own firing order, the R0 rules fire exactly when no rule of
    ``best`` matches, and the one R0's conflict resolution would pick. Rules of
    R0 that ``best`` already has (same conditions and actions) are left out.
    """
    have = {rule_key(r) for r in best}
    order = sorted(range(len(r0)), key=lambda i: -r0[i].strength)  # stable: ties by index
    out: list[Rule] = []
    for i in order:
        k = rule_key(r0[i])
        if k not in have:
            have.add(k)
            out.append(r0[i].with_strength(0.0))
    return tuple(out)


def rule_file_text(
    name: str,
    z: Zeigler,
    *,
    provenance: Mapping[int, tuple[Source, ...]] | None = None,
    fallback: bool | None = None,
) -> str:
    """A species' (or the collaboration's) best-so-far set in canonical rule language.

    A comment block above says where it comes from; each rule carries its
    master-set statistics (and, for the collaboration, the species rules it was
    merged from) as comments. With ``fallback`` (default: for the collaboration
    only) the instance's R0 follows the set as strength-0 rules
    (:func:`fallback_rules`), so the file alone acts on held-out maps as the set
    did in training, where frozen states fell back to R0.
    """
    from rulelang.printer import FileComments, format_rule_set

    best = z.best
    entry = z.history.best
    ids: tuple[int, ...] = entry.rule_ids if entry is not None else ()
    preamble = [
        f"{name}: best-so-far rule set after generation {z.generation}",
        f"best-so-far CR {z.best_cr:.2f} (re-tested)"
        + (f", accepted in generation {entry.generation}" if entry is not None else ""),
    ]
    if fallback is None:
        fallback = name == COLLABORATION
    extra = fallback_rules(best.rules, z.r0) if fallback and best.rules else ()
    comments: dict[int, tuple[str, ...]] = {}
    for i, rid in enumerate(ids[: len(best.rules)]):
        lines: list[str] = []
        if rid in z.master:
            e = z.master.get(rid)
            rating = "unrated" if e.rating is None else f"rating {e.rating:.2f}"
            lines.append(
                f"rule {rid} ({e.origin}, generation {e.created}): {rating}, "
                f"selected {e.selected}, fired {e.fired}"
            )
        else:
            lines.append(f"rule {rid}: weeded from the master set since")
        if provenance and rid in provenance:
            lines.append(
                "merged from " + ", ".join(f"{s.species} rule {s.key}" for s in provenance[rid])
            )
        comments[i] = tuple(lines)
    if extra:
        n = len(best.rules)
        preamble.append(
            f"rules {n + 1}-{n + len(extra)}: the R0 it ran with, as strength-0 fallback "
            "(they fire only where no rule above matches, as R0 did in training)"
        )
        comments[n] = ("fallback: R0 (the frozen-state subtask's rule set in training)",)
        best = best.with_rules(best.rules + extra)
    return format_rule_set(best, comments=FileComments(preamble=tuple(preamble), rules=comments))


def history_lines(report: CoevolutionReport) -> list[dict[str, Any]]:
    """The history.jsonl lines of one step: the collaboration's generation (one behind
    the species, see :meth:`zeigler.coevolve.Coevolution.step`), then each species'."""
    out = []
    if report.collaboration is not None:
        extra: dict[str, Any] = {
            "wall_s": round(report.wall_s.get(COLLABORATION, 0.0), 4),
            "remerged": report.merge is not None,
            "feedback": round(report.feedback, 6),
        }
        if report.merge is not None:
            extra["merged_rules"] = report.merge.rules
            extra["merge_states"] = report.merge.states
            extra["merge_steps"] = report.merge.steps
            extra["merge_kinds"] = dict(report.merge.kinds)
            extra["injected"] = report.merge.injected
        out.append(report_line(COLLABORATION, report.collaboration, extra))
    out.extend(
        report_line(name, r, {"wall_s": round(report.wall_s.get(name, 0.0), 4)})
        for name, r in report.species
    )
    return out
