"""Cooperative coevolution: one learner per species plus their collaboration (docs/design.md §6).

The package by concept: :mod:`~zeigler.coevolve.config` (its parameters),
:mod:`~zeigler.coevolve.seeds` (the spawn keys of every problem),
:mod:`~zeigler.coevolve.learners` (what the coordinator drives),
:mod:`~zeigler.coevolve.coordinator` (:class:`Coevolution`: merge, feedback, persistence),
:mod:`~zeigler.coevolve.joint` (rule sets acting together),
:mod:`~zeigler.coevolve.collect` (representatives on the merge problems),
:mod:`~zeigler.coevolve.reports` (what a generation reports) and
:mod:`~zeigler.coevolve.output` (rule files and history lines). Their public names are
importable from here.
"""

from zeigler.coevolve.collect import (
    RobotStateCollector,
    StateCollector,
    alone_fitness,
    alone_fitness_and_steps,
)
from zeigler.coevolve.config import (
    COEVOLUTION_SEARCH,
    CoevolutionConfig,
    coevolution_zeigler_config,
)
from zeigler.coevolve.coordinator import Coevolution
from zeigler.coevolve.joint import JointController
from zeigler.coevolve.learners import Learner, learner_factory, run_rounds
from zeigler.coevolve.output import fallback_rules, history_lines, rule_file_text
from zeigler.coevolve.reports import CoevolutionReport, MergeReport, report_line
from zeigler.coevolve.seeds import HELD_OUT_KEY, MERGE_KEY, held_out_seeds, merge_seeds

__all__ = [
    "COEVOLUTION_SEARCH",
    "HELD_OUT_KEY",
    "MERGE_KEY",
    "Coevolution",
    "CoevolutionConfig",
    "CoevolutionReport",
    "JointController",
    "Learner",
    "MergeReport",
    "RobotStateCollector",
    "StateCollector",
    "alone_fitness",
    "alone_fitness_and_steps",
    "coevolution_zeigler_config",
    "fallback_rules",
    "held_out_seeds",
    "history_lines",
    "learner_factory",
    "merge_seeds",
    "report_line",
    "rule_file_text",
    "run_rounds",
]
