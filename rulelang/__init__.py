"""rulelang: the rule language (grammar, AST, printer, validation) and its inference engine."""

from rulelang.ast import (
    Action,
    ActionDecl,
    Condition,
    Header,
    Rule,
    RuleSet,
    SensorDecl,
    Setting,
    Span,
)
from rulelang.engine import (
    CoverConfig,
    Decision,
    Engine,
    EngineConfig,
    FrozenPolicy,
    make_cover_rule,
)
from rulelang.errors import (
    ErrorList,
    InternalError,
    RuleLimitError,
    RuleSemanticError,
    RuleSyntaxError,
    SourceError,
    ZeiglerError,
)
from rulelang.inference import BatchInference, InferenceStats
from rulelang.matcher import (
    CompiledMatcher,
    ReferenceMatcher,
    Strategy,
    reference_winner,
)
from rulelang.parser import CheckResult, check, check_text, parse, parse_file, parse_with_comments
from rulelang.printer import FileComments, format_rule, format_rule_set
from rulelang.schema import Domain, Schema, Variable
from rulelang.table import Table, from_table, read_table, to_table
from rulelang.trace import Trace, TraceStep, render_trace
from rulelang.validate import find_errors, validate

__all__ = [
    "Action",
    "ActionDecl",
    "Condition",
    "Domain",
    "ErrorList",
    "Header",
    "InternalError",
    "Rule",
    "RuleLimitError",
    "RuleSemanticError",
    "RuleSet",
    "RuleSyntaxError",
    "Schema",
    "SensorDecl",
    "Setting",
    "SourceError",
    "Span",
    "Variable",
    "ZeiglerError",
]
__all__ += [
    "BatchInference",
    "CompiledMatcher",
    "CoverConfig",
    "Decision",
    "Engine",
    "EngineConfig",
    "FrozenPolicy",
    "InferenceStats",
    "ReferenceMatcher",
    "Strategy",
    "Trace",
    "TraceStep",
    "make_cover_rule",
    "reference_winner",
    "render_trace",
]
__all__ += [
    "CheckResult",
    "FileComments",
    "Table",
    "check",
    "check_text",
    "find_errors",
    "format_rule",
    "format_rule_set",
    "from_table",
    "parse",
    "parse_file",
    "parse_with_comments",
    "read_table",
    "to_table",
    "validate",
]
