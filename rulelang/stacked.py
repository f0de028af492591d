"""Many rule sets compiled into one set of flat tables, for numba kernels that decide for
episodes of all of them at once (docs/design.md §3).

:class:`StackedRules` takes rule sets, each with its R0 set and engine configuration
(a *group*), and lays out what ``rulelang._jit.decide`` needs: every distinct rule body
once (its conditions and its actions' rows), every distinct rule set once as a bitset
index in :class:`~rulelang.matcher.CompiledMatcher`'s layout with its rules' strengths
(candidates that share a set share its index), and per group its set, its frozen-state
answer (the R0 subtask, straight to covering, or nothing) and its covering
configuration. Rules and bodies are told apart by identity: a job's rule sets that
share rule objects, or condition and action tuples (the edits of one incumbent, which
re-rank strengths), share their rows.

The kernels implement :class:`~rulelang.inference.BatchInference`'s semantics for the
strength strategy without partial matching; :func:`supported` says whether a
configuration is one of those. :func:`cover_rule` turns a covering rule the kernels
made back into a :class:`~rulelang.ast.Rule`, equal to the one
:func:`~rulelang.engine.make_cover_rule` would have made.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rulelang.ast import Action, Condition, Rule, Setting, natural_key
from rulelang.engine import EngineConfig, FrozenPolicy
from rulelang.resolution import Strategy
from rulelang.schema import Schema

__all__ = ["CoverBuilder", "StackedRules", "supported"]

Group = tuple[Sequence[Rule], Sequence[Rule], EngineConfig]


def supported(config: EngineConfig) -> bool:
    """The stacked kernels decide as ``BatchInference`` does under this configuration."""
    return config.strategy is Strategy.STRENGTH and config.frozen_policy is not FrozenPolicy.PARTIAL


@dataclass(frozen=True, slots=True)
class StackedRules:
    """The flat tables of some groups (build with :meth:`build`).

    Attributes:
        tables, acts, groups, domains: the argument tuples of ``rulelang._jit.decide``
            and ``add_cover`` (see there).
        n_rules: per group, the size of its rule set.
        n_r0: per group, the size of its R0 set (0 when the subtask never runs).
        r0_base: per group, the start of its R0 rules' "fired" flags.
        max_cols: the most constrained sensors of any table (the kernels' scratch).
    """

    tables: tuple[np.ndarray, ...]
    acts: tuple[np.ndarray, ...]
    groups: tuple[np.ndarray, ...]
    domains: tuple[np.ndarray, ...]
    n_rules: np.ndarray
    n_r0: np.ndarray
    r0_base: np.ndarray
    max_cols: int

    @classmethod
    def build(cls, groups: Sequence[Group], schema: Schema) -> StackedRules | None:
        """The tables of ``groups`` (rule set, R0, configuration) over ``schema``; None
        when they do not apply: an unsupported configuration, a rule naming a sensor or
        control variable the schema lacks (the engine reports it), or a sensor whose
        cut points span more than the dense lookup's limit."""
        from rulelang import _jit

        if not all(supported(cfg) for _, _, cfg in groups):
            return None
        col = {s: k for k, s in enumerate(schema.sensor_names)}
        act_col = {a: k for k, a in enumerate(schema.action_names)}
        n_s, n_a = len(col), len(act_col)
        # A rule's body (its conditions and actions) is laid out once for all the rules
        # that share its condition and action tuples: the edits of one incumbent share
        # them (a new strength makes a new rule, not new tuples).
        body_of: dict[tuple[int, int], int] = {}
        cond_off = [0]
        cond_col: list[int] = []
        cond_lo: list[int] = []
        cond_hi: list[int] = []
        act_off: list[int] = []
        act_len: list[int] = []
        act_rows: list[list[int]] = []
        keep: list[object] = []  # the tuples whose ids are keys, alive while building

        def rule_id(r: Rule) -> int:
            key = (id(r.conditions), id(r.actions))
            u = body_of.get(key)
            if u is not None:
                return u
            u = body_of[key] = len(act_off)
            keep.append((r.conditions, r.actions))
            for c in r.conditions:
                cond_col.append(col[c.sensor])
                cond_lo.append(c.lo)
                cond_hi.append(c.hi)
            cond_off.append(len(cond_col))
            act_off.append(len(act_rows))
            act_len.append(max(len(r.actions), 1))
            for k in range(max(len(r.actions), 1)):
                row = [0] * n_a
                if k < len(r.actions):
                    for s in r.actions[k].settings:
                        row[act_col[s.variable]] = s.value
                act_rows.append(row)
            return u

        table_of: dict[tuple[int, ...], int] = {}
        table_rules: list[list[int]] = []
        table_strength: list[float] = []

        def table_id(rules: Sequence[Rule]) -> int:
            key = tuple(id(r) for r in rules)
            t = table_of.get(key)
            if t is None:
                t = table_of[key] = len(table_rules)
                table_rules.append([rule_id(r) for r in rules])
                table_strength.extend(r.strength for r in rules)
            return t

        cfg_of: dict[tuple[int, tuple[bool, ...]], int] = {}
        g_table, g_r0, g_cfg, n_rules, n_r0 = [], [], [], [], []
        try:
            for rules, r0, cfg in groups:
                g_table.append(table_id(rules))
                n_rules.append(len(rules))
                same = len(r0) == len(rules) and all(a is b for a, b in zip(r0, rules, strict=True))
                if not same:
                    for r in r0:
                        rule_id(r)  # the engine checks R0's rules too
                if cfg.frozen_policy is FrozenPolicy.NONE:
                    g_r0.append(_jit.FROZEN_NOTHING)
                    n_r0.append(0)
                elif cfg.max_depth < 1 or not r0 or same:
                    # the subtask cannot fire (no R0, or R0 is the set that just failed)
                    g_r0.append(_jit.R0_NONE)
                    n_r0.append(0)
                else:
                    g_r0.append(table_id(r0))
                    n_r0.append(len(r0))
                ex = tuple(name in cfg.cover.exclude for name in schema.sensor_names)
                g_cfg.append(cfg_of.setdefault((cfg.cover.window, ex), len(cfg_of)))
        except KeyError:  # an unknown sensor or control variable
            return None

        i64 = np.int64
        t_rule_off = np.zeros(len(table_rules) + 1, dtype=i64)
        t_rule_off[1:] = np.cumsum([len(t) for t in table_rules])
        t_rules = np.array([u for t in table_rules for u in t], dtype=i64)
        u_cond_off = np.array(cond_off, dtype=i64)
        c_col_in = np.array(cond_col, dtype=i64)
        c_lo_in = np.array(cond_lo, dtype=i64)
        c_hi_in = np.array(cond_hi, dtype=i64)
        t_strength = np.array(table_strength, dtype=np.float64)
        order = np.zeros(t_rules.size, dtype=i64)
        n_t = len(table_rules)
        sizes = np.zeros((n_t, 3), dtype=i64)
        args = (n_s, t_rule_off, t_rules, u_cond_off, c_col_in, c_lo_in, c_hi_in, t_strength)
        if not _jit.table_sizes(*args, order, sizes):
            return None
        t_col_off = np.zeros(n_t + 1, dtype=i64)
        t_col_off[1:] = np.cumsum(sizes[:, 0])
        n_of = np.diff(t_rule_off)
        t_words = (n_of + 63) // 64
        row_words = sizes[:, 1] * t_words
        t_row_base = np.zeros(n_t, dtype=i64)
        t_row_base[1:] = np.cumsum(row_words)[:-1]
        lut_base = np.zeros(n_t, dtype=i64)
        lut_base[1:] = np.cumsum(sizes[:, 2])[:-1]
        n_c = int(t_col_off[-1])
        c_col = np.zeros(n_c, dtype=i64)
        c_vmin = np.zeros(n_c, dtype=i64)
        c_vmax_off = np.zeros(n_c, dtype=i64)
        c_lut_off = np.zeros(n_c, dtype=i64)
        lut = np.zeros(int(sizes[:, 2].sum()), dtype=i64)
        rows = np.zeros(int(row_words.sum()), dtype=np.uint64)
        _jit.table_fill(
            *args,
            order,
            t_col_off,
            t_row_base,
            t_words,
            lut_base,
            c_col,
            c_vmin,
            c_vmax_off,
            c_lut_off,
            lut,
            rows,
        )
        windows = np.zeros(len(cfg_of), dtype=i64)
        exclude = np.zeros((len(cfg_of), n_s), dtype=np.bool_)
        for (w, ex), k in cfg_of.items():
            windows[k] = w
            exclude[k] = ex
        r0_sizes = np.array(n_r0, dtype=i64)
        r0_base = np.zeros(len(groups), dtype=i64)
        if len(groups):
            r0_base[1:] = np.cumsum(r0_sizes)[:-1]
        dom = [var.domain.values for var in schema.sensors]
        adom = [var.domain.values for var in schema.actions]
        domains = (
            np.concatenate([[0], np.cumsum([len(d) for d in dom])]).astype(i64),
            np.array([v for d in dom for v in d], dtype=i64),
            np.concatenate([[0], np.cumsum([len(d) for d in adom])]).astype(i64),
            np.array([v for d in adom for v in d], dtype=i64),
        )
        acts = (
            np.array(act_off, dtype=i64),
            np.array(act_len, dtype=i64),
            np.array(act_rows, dtype=i64).reshape(len(act_rows), n_a),
            np.zeros(n_a, dtype=i64),
        )
        tables = (
            t_rule_off,
            t_rules,
            order,
            t_col_off,
            t_row_base,
            t_words.astype(i64),
            c_col,
            c_vmin,
            c_vmax_off,
            c_lut_off,
            lut,
            rows,
            t_strength,
        )
        grp = (
            np.array(g_table, dtype=i64),
            np.array(g_r0, dtype=i64),
            np.array(g_cfg, dtype=i64),
            r0_base,
            windows,
            exclude,
        )
        return cls(
            tables,
            acts,
            grp,
            domains,
            np.array(n_rules, dtype=i64),
            r0_sizes,
            r0_base,
            int(sizes[:, 0].max()) if n_t else 0,
        )


class CoverBuilder:
    """Covering rules from the kernels' arrays, as :class:`~rulelang.ast.Rule` values.

    A cover's row of lower and upper bounds (the int64 extremes where it has no
    condition) and its action row give the rule ``make_cover_rule`` made: its
    conditions in the order a rule keeps them (by :func:`~rulelang.ast.natural_key`),
    one action setting every control variable, strength 0. Equal conditions and
    actions are made once and shared (and so pickled once).
    """

    def __init__(self, schema: Schema) -> None:
        names = schema.sensor_names
        self._sensors = names
        self._actions = schema.action_names
        self._order = sorted(range(len(names)), key=lambda k: natural_key(names[k]))
        self._conds: dict[tuple[int, int, int], Condition] = {}
        self._acts: dict[tuple[int, ...], Action] = {}
        self._none = int(np.iinfo(np.int64).min)

    def rule(self, lo: np.ndarray, hi: np.ndarray, act: np.ndarray) -> Rule:
        """The covering rule with bounds ``lo``, ``hi`` and action row ``act``."""
        return self.rules(lo[None, :], hi[None, :], act[None, :])[0]

    def rules(self, lo: np.ndarray, hi: np.ndarray, act: np.ndarray) -> list[Rule]:
        """The covering rules of rows of bounds ``lo``, ``hi`` (C, S) and actions (C, A)."""
        n_c = lo.shape[0]
        if n_c == 0:
            return []
        order = np.asarray(self._order, dtype=np.int64)
        lo_o, hi_o = lo[:, order], hi[:, order]
        con = lo_o != self._none
        col = np.broadcast_to(order, lo_o.shape)[con]
        # one Condition per distinct (sensor, lo, hi), in row order
        uniq, inv = _distinct_rows(np.stack([col, lo_o[con], hi_o[con]], axis=1))
        made = [self._condition(k, a, b) for k, a, b in uniq.tolist()]
        flat = [made[j] for j in inv.tolist()]
        ends = np.cumsum(con.sum(axis=1)).tolist()
        acts_u, acts_inv = _distinct_rows(act)
        actions = [(self._action(tuple(v)),) for v in acts_u.tolist()]
        out = []
        start = 0
        for end, a in zip(ends, acts_inv.reshape(-1).tolist(), strict=True):
            out.append(_cover(tuple(flat[start:end]), actions[a]))
            start = end
        return out

    def _condition(self, k: int, lo: int, hi: int) -> Condition:
        c = self._conds.get((k, lo, hi))
        if c is None:
            c = self._conds[(k, lo, hi)] = Condition(self._sensors[k], lo, hi)
        return c

    def _action(self, values: tuple[int, ...]) -> Action:
        action = self._acts.get(values)
        if action is None:
            settings = tuple(Setting(n, v) for n, v in zip(self._actions, values, strict=True))
            action = self._acts[values] = Action(settings)
        return action


def _distinct_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, axis=0, return_inverse=True)`` for an int64 (N, K) array, as one
    integer per row when the rows' ranges allow (sorting rows as bytes is far slower)."""
    if a.shape[0] == 0:
        return a, np.zeros(0, dtype=np.int64)
    mn = a.min(axis=0)
    span = a.max(axis=0) - mn + 1
    if float(np.prod(span.astype(np.float64))) < 2.0**62:
        weights = np.concatenate([np.cumprod(span[::-1])[::-1][1:], [1]])
        code = (a - mn) @ weights
        _, first, inv = np.unique(code, return_index=True, return_inverse=True)
        return a[first], inv.reshape(-1)
    uniq, inv = np.unique(a, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


_new = object.__new__
_set = object.__setattr__


def _cover(conditions: tuple[Condition, ...], actions: tuple[Action, ...]) -> Rule:
    """``Rule(conditions, actions, 0.0)`` for conditions already in a rule's order, made
    as unpickling makes a rule (``rulelang.ast._restore``), without sorting them again:
    the fields set directly."""
    r = _new(Rule)
    _set(r, "conditions", conditions)
    _set(r, "actions", actions)
    _set(r, "strength", 0.0)
    _set(r, "span", None)
    return r
