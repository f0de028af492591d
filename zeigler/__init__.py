"""zeigler: Zeigler's adaptive expert system and cooperative coevolution, joining rulelang
and robotsim."""

from zeigler.config import ZeiglerConfig
from zeigler.controller import RuleController
from zeigler.driver import run_species
from zeigler.evolve import GenerationReport, Zeigler
from zeigler.history import HistoryEntry, RuleHistory
from zeigler.master import MasterRule, MasterRuleSet
from zeigler.robot_task import RobotTask
from zeigler.rundir import RunDirectory
from zeigler.task import Evaluation, PursuitTask, Task

__all__ = [
    "Evaluation",
    "GenerationReport",
    "HistoryEntry",
    "MasterRule",
    "MasterRuleSet",
    "PursuitTask",
    "RobotTask",
    "RuleController",
    "RuleHistory",
    "RunDirectory",
    "Task",
    "Zeigler",
    "ZeiglerConfig",
    "run_species",
]
