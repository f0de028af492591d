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
        if not all(supported(cfg) for _, _, cfg in groups):
            return None
        layout = _Layout(schema)
        try:
            per_group = [layout.group(rules, r0, cfg) for rules, r0, cfg in groups]
        except KeyError:  # an unknown sensor or control variable
            return None
        bitsets = layout.bitsets()
        if bitsets is None:
            return None
        g_table, g_r0, g_cfg, n_rules, n_r0 = ([g[k] for g in per_group] for k in range(5))
        i64 = np.int64
        windows = np.zeros(len(layout.cfg_of), dtype=i64)
        exclude = np.zeros((len(layout.cfg_of), layout.n_s), dtype=np.bool_)
        for (w, ex), k in layout.cfg_of.items():
            windows[k] = w
            exclude[k] = ex
        r0_sizes = np.array(n_r0, dtype=i64)
        r0_base = np.zeros(len(groups), dtype=i64)
        if len(groups):
            r0_base[1:] = np.cumsum(r0_sizes)[:-1]
        grp = (
            np.array(g_table, dtype=i64),
            np.array(g_r0, dtype=i64),
            np.array(g_cfg, dtype=i64),
            r0_base,
            windows,
            exclude,
        )
        tables, max_cols = bitsets
        return cls(
            tables,
            layout.actions(),
            grp,
            _domains(schema),
            np.array(n_rules, dtype=i64),
            r0_sizes,
            r0_base,
            max_cols,
        )


class _Layout:
    """What :meth:`StackedRules.build` lays out, as it goes: each distinct rule body once
    (by the identity of its condition and action tuples: the edits of one incumbent
    share them, a new strength makes a new rule, not new tuples), each distinct rule
    set once (by its rules' identities), each covering configuration once."""

    def __init__(self, schema: Schema) -> None:
        self.col = {s: k for k, s in enumerate(schema.sensor_names)}
        self.act_col = {a: k for k, a in enumerate(schema.action_names)}
        self.n_s, self.n_a = len(self.col), len(self.act_col)
        self.sensor_names = schema.sensor_names
        self.body_of: dict[tuple[int, int], int] = {}
        self.cond_off = [0]
        self.cond_col: list[int] = []
        self.cond_lo: list[int] = []
        self.cond_hi: list[int] = []
        self.act_off: list[int] = []
        self.act_len: list[int] = []
        self.act_rows: list[list[int]] = []
        self.keep: list[object] = []  # the tuples whose ids are keys, alive while building
        self.table_of: dict[tuple[int, ...], int] = {}
        self.table_rules: list[list[int]] = []
        self.table_strength: list[float] = []
        self.cfg_of: dict[tuple[int, tuple[bool, ...]], int] = {}

    def rule_id(self, r: Rule) -> int:
        """The number of ``r``'s body (laid out on first sight); KeyError for a name the
        schema lacks."""
        key = (id(r.conditions), id(r.actions))
        u = self.body_of.get(key)
        if u is not None:
            return u
        u = self.body_of[key] = len(self.act_off)
        self.keep.append((r.conditions, r.actions))
        for c in r.conditions:
            self.cond_col.append(self.col[c.sensor])
            self.cond_lo.append(c.lo)
            self.cond_hi.append(c.hi)
        self.cond_off.append(len(self.cond_col))
        self.act_off.append(len(self.act_rows))
        self.act_len.append(max(len(r.actions), 1))
        for k in range(max(len(r.actions), 1)):
            row = [0] * self.n_a
            if k < len(r.actions):
                for st in r.actions[k].settings:
                    row[self.act_col[st.variable]] = st.value
            self.act_rows.append(row)
        return u

    def table_id(self, rules: Sequence[Rule]) -> int:
        """The number of the rule set ``rules`` (laid out on first sight)."""
        key = tuple(id(r) for r in rules)
        t = self.table_of.get(key)
        if t is None:
            t = self.table_of[key] = len(self.table_rules)
            self.table_rules.append([self.rule_id(r) for r in rules])
            self.table_strength.extend(r.strength for r in rules)
        return t

    def group(
        self, rules: Sequence[Rule], r0: Sequence[Rule], cfg: EngineConfig
    ) -> tuple[int, int, int, int, int]:
        """One group's table, frozen-state answer (an R0 table or a ``_jit`` code),
        covering configuration, set size and R0 size."""
        from rulelang import _jit

        table = self.table_id(rules)
        same = len(r0) == len(rules) and all(a is b for a, b in zip(r0, rules, strict=True))
        if not same:
            for r in r0:
                self.rule_id(r)  # the engine checks R0's rules too
        if cfg.frozen_policy is FrozenPolicy.NONE:
            r0_code, n_r0 = _jit.FROZEN_NOTHING, 0
        elif cfg.max_depth < 1 or not r0 or same:
            # the subtask cannot fire (no R0, or R0 is the set that just failed)
            r0_code, n_r0 = _jit.R0_NONE, 0
        else:
            r0_code, n_r0 = self.table_id(r0), len(r0)
        ex = tuple(name in cfg.cover.exclude for name in self.sensor_names)
        cfg_k = self.cfg_of.setdefault((cfg.cover.window, ex), len(self.cfg_of))
        return table, r0_code, cfg_k, len(rules), n_r0

    def actions(self) -> tuple[np.ndarray, ...]:
        """The bodies' action rows: offsets, lengths, rows, and the default action."""
        i64 = np.int64
        return (
            np.array(self.act_off, dtype=i64),
            np.array(self.act_len, dtype=i64),
            np.array(self.act_rows, dtype=i64).reshape(len(self.act_rows), self.n_a),
            np.zeros(self.n_a, dtype=i64),
        )

    def bitsets(self) -> tuple[tuple[np.ndarray, ...], int] | None:
        """Every rule set's bitset index (``_jit.table_sizes`` / ``table_fill``) as the
        ``tables`` tuple, and the most constrained sensors of any; None when some
        sensor's cut points span more than the dense limit."""
        from rulelang import _jit

        i64 = np.int64
        n_t = len(self.table_rules)
        t_rule_off = np.zeros(n_t + 1, dtype=i64)
        t_rule_off[1:] = np.cumsum([len(t) for t in self.table_rules])
        t_rules = np.array([u for t in self.table_rules for u in t], dtype=i64)
        args = (
            self.n_s,
            t_rule_off,
            t_rules,
            np.array(self.cond_off, dtype=i64),
            np.array(self.cond_col, dtype=i64),
            np.array(self.cond_lo, dtype=i64),
            np.array(self.cond_hi, dtype=i64),
            np.array(self.table_strength, dtype=np.float64),
        )
        order = np.zeros(t_rules.size, dtype=i64)
        sizes = np.zeros((n_t, 3), dtype=i64)
        if not _jit.table_sizes(*args, order, sizes):
            return None
        t_col_off = np.zeros(n_t + 1, dtype=i64)
        t_col_off[1:] = np.cumsum(sizes[:, 0])
        t_words = (np.diff(t_rule_off) + 63) // 64
        row_words = sizes[:, 1] * t_words
        t_row_base = np.zeros(n_t, dtype=i64)
        t_row_base[1:] = np.cumsum(row_words)[:-1]
        lut_base = np.zeros(n_t, dtype=i64)
        lut_base[1:] = np.cumsum(sizes[:, 2])[:-1]
        n_c = int(t_col_off[-1])
        c_col, c_vmin, c_vmax_off, c_lut_off = (np.zeros(n_c, dtype=i64) for _ in range(4))
        lut = np.zeros(int(sizes[:, 2].sum()), dtype=i64)
        rows = np.zeros(int(row_words.sum()), dtype=np.uint64)
        fill = (t_col_off, t_row_base, t_words, lut_base, c_col, c_vmin, c_vmax_off, c_lut_off)
        _jit.table_fill(*args, order, *fill, lut, rows)
        index = (c_col, c_vmin, c_vmax_off, c_lut_off, lut, rows, args[-1])
        tables = (t_rule_off, t_rules, order, t_col_off, t_row_base, t_words.astype(i64), *index)
        return tables, int(sizes[:, 0].max()) if n_t else 0


def _domains(schema: Schema) -> tuple[np.ndarray, ...]:
    """The sensors' and the actions' domain values, flat, each with its offsets."""
    i64 = np.int64
    dom = [var.domain.values for var in schema.sensors]
    adom = [var.domain.values for var in schema.actions]
    return (
        np.concatenate([[0], np.cumsum([len(d) for d in dom])]).astype(i64),
        np.array([v for d in dom for v in d], dtype=i64),
        np.concatenate([[0], np.cumsum([len(d) for d in adom])]).astype(i64),
        np.array([v for d in adom for v in d], dtype=i64),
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
