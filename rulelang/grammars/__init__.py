"""The rule language's grammar, ``rule.lark``: package data, loaded by :mod:`rulelang.parser`."""
