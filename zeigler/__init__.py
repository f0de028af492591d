"""zeigler: Zeigler's adaptive expert system and cooperative coevolution, joining rulelang
and robotsim."""

from zeigler.config import ZeiglerConfig
from zeigler.controller import RuleController
from zeigler.evolve import GenerationReport, Zeigler
from zeigler.history import HistoryEntry, RuleHistory
from zeigler.master import MasterRule, MasterRuleSet
from zeigler.robot_task import RobotTask
from zeigler.run import Run, RunSpec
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
    "Run",
    "RunDirectory",
    "RunSpec",
    "Task",
    "Zeigler",
    "ZeiglerConfig",
]
