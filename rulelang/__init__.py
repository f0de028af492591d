"""rulelang: the rule language (grammar, AST, printer, schema validation) and its inference engine."""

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
from rulelang.errors import (
    ErrorList,
    RuleSemanticError,
    RuleSyntaxError,
    SourceError,
    ZeiglerError,
)
from rulelang.schema import Domain, Schema, Variable

__all__ = [
    "Action",
    "ActionDecl",
    "Condition",
    "Domain",
    "ErrorList",
    "Header",
    "Rule",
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
