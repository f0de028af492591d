"""Batched inference over many episodes in lock-step (design.md §3), with f_ip / tf_p statistics.

The semantics (frozen states, covering, sequences, random numbers) are those of
:mod:`rulelang.engine`; :class:`BatchInference` applies them with numpy to B
episodes at once, looping in Python only over the (few) frozen episodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rulelang.ast import Rule
from rulelang.engine import Decision, Engine, FrozenPolicy
from rulelang.matcher import JitTables
from rulelang.resolution import Strategy
from rulelang.trace import Trace, TraceStep

__all__ = ["BatchInference", "EpisodeRngs", "InferenceStats"]


class EpisodeRngs(Protocol):
    """One generator per episode: ``rngs[i]`` is episode i's stream."""

    def __getitem__(self, i: int) -> np.random.Generator: ...


@dataclass(frozen=True, slots=True)
class InferenceStats:
    """Firing counts of a batch run (docs/design.md §3, §5.2: f_ip and tf_p).

    Entry ``i`` is ``rules[i]`` with ``origin[i]``: ``"set"`` for the problem-space
    rules the run started with (entries ``0 .. n_set-1``, in the engine's order),
    then, in order of first appearance, ``"r0"`` for R0 rules fired by the frozen
    subtask and ``"cover"`` for covering rules. :attr:`firings` ``[p, i]`` is f_ip (how
    many times entry i was chosen in episode p) and ``total[p]`` is tf_p, the sum of
    the row: every firing is some entry's. ``episode[i]`` is the episode a covering
    rule was made in (and the only one it can fire in); -1 for other entries.

    A covering rule fires only in its own episode, so its column of ``firings`` is
    zero but for one cell: the counts are kept as ``shared`` (B, n) for the other
    entries (entry i in column ``column[i]``) and ``cover_count[i]`` for the
    covering ones (``column[i] == -1``); a batch of thousands of episodes that cover
    a few times each stays small. :attr:`firings` makes the full matrix.
    """

    rules: tuple[Rule, ...]
    origin: tuple[str, ...]
    shared: np.ndarray
    total: np.ndarray
    episode: tuple[int, ...] = ()
    column: tuple[int, ...] = ()
    cover_count: tuple[int, ...] = ()

    @property
    def firings(self) -> np.ndarray:
        """(B, entries) f_ip."""
        out = np.zeros((self.total.shape[0], len(self.rules)), dtype=np.int64)
        col = np.array(self.column, dtype=np.int64)
        own = np.flatnonzero(col >= 0)
        out[:, own] = self.shared[:, col[own]]
        cover = np.flatnonzero(col < 0)
        episode = np.array(self.episode, dtype=np.int64)
        out[episode[cover], cover] = np.array(self.cover_count, dtype=np.int64)[cover]
        return out

    def set_firings(self) -> np.ndarray:
        """(B, n_set) f_ip of the problem-space rules (a view; the leading entries)."""
        return self.shared[:, : self.n_set]

    @property
    def n_set(self) -> int:
        """Number of problem-space rules (the leading entries)."""
        return self.origin.count("set")

    def indices(self, origin: str) -> tuple[int, ...]:
        """Entries of one origin (``set``, ``r0`` or ``cover``)."""
        return tuple(i for i, o in enumerate(self.origin) if o == origin)


class BatchInference:
    """Lock-step inference for ``n_episodes`` episodes (docs/design.md §3), vectorised with numpy.

    Episodes are independent: a covering rule joins the current set of the
    episode that made it (an engine of its own for that episode), and with
    per-episode generators (``rng`` indexable, e.g. ``robotsim.EpisodeStreams``)
    every draw of episode i comes from ``rng[i]``. An episode's decisions then do
    not depend on the other episodes of the batch, so a batch can be split or
    joined at will. Episodes without a pending sequence and with a matching
    rule of the shared set are decided with one batched matcher call; the
    others (covered or frozen) one by one (ascending index) through
    :meth:`Engine.decide`.

    Args:
        engine: the engine to run (not modified).
        n_episodes: B, the number of episodes (rows of the state arrays).
        rng: per-episode generators, or one generator all episodes draw from in turn.
        trace: record a :class:`TraceStep` per step (single-episode runs only).
    """

    def __init__(
        self,
        engine: Engine,
        n_episodes: int,
        rng: np.random.Generator | EpisodeRngs,
        *,
        trace: bool = False,
    ) -> None:
        if trace and n_episodes != 1:
            raise ValueError("tracing is for single-episode runs (n_episodes == 1)")
        self._engine = engine.copy()
        self._shared_rng = rng if isinstance(rng, np.random.Generator) else None
        self._rngs = rng
        #: episodes with covering rules: the covers (rule, entry), engine-index -> entry
        #: map, and (made when needed) an engine of the shared set plus the covers
        self._ep_covers: dict[int, list[tuple[Rule, int]]] = {}
        self._ep_entry: dict[int, np.ndarray] = {}
        self._ep_engine: dict[int, Engine] = {}
        # With the strength strategy a matching shared rule of strength >= 0 always beats
        # a covering rule (strength 0, later in order): covers need a look only where
        # nothing matched. A negative strength loses to a cover, so it takes the full path.
        self._simple = (
            engine.config.strategy is Strategy.STRENGTH
            and engine.config.frozen_policy is not FrozenPolicy.PARTIAL
            and all(r.strength >= 0 for r in engine.rules)
        )
        self._entry_episode: list[int] = []
        self.n_episodes = n_episodes
        self._names = engine.schema.sensor_names
        self._action_names = engine.schema.action_names
        self._default = np.array(
            [engine.default_action[a] for a in self._action_names], dtype=np.int64
        )
        self._entries: list[Rule] = []
        self._origin: list[str] = []
        self._steps: list[np.ndarray] = []  # per entry: (k, A) action rows
        self._r0_entry: dict[int, int] = {}
        # f_ip of the non-covering entries (entry -> column), and per covering entry its
        # count (it fires in its own episode only): see InferenceStats
        self._column = np.zeros(8, dtype=np.int64)
        self._n_columns = 0
        self._cover_count = np.zeros(8, dtype=np.int64)
        for r in engine.rules:
            self._new_entry(r, "set")
        self._cur_entry = np.arange(len(engine.rules), dtype=np.int64)
        self._rebuild_tables()
        self._firings = np.zeros((n_episodes, max(len(self._entries), 8)), dtype=np.int64)
        self._total = np.zeros(n_episodes, dtype=np.int64)
        self._pending = np.full(n_episodes, -1, dtype=np.int64)
        self._n_pending = 0  # episodes in the middle of a sequence
        self._pos = np.zeros(n_episodes, dtype=np.int64)
        self._trace: Trace | None = [] if trace else None
        self._t = 0

    # ----------------------------------------------------------- entries

    def _new_entry(self, rule: Rule, origin: str, episode: int = -1) -> int:
        rows = [
            [self._engine.action_of(rule, k)[a] for a in self._action_names]
            for k in range(max(len(rule.actions), 1))
        ]
        self._entries.append(rule)
        self._origin.append(origin)
        self._entry_episode.append(episode)
        k = len(self._entries) - 1
        if k >= self._column.size:  # room for twice as many entries
            self._column = np.pad(self._column, (0, self._column.size))
            self._cover_count = np.pad(self._cover_count, (0, self._cover_count.size))
        if origin == "cover":
            self._column[k] = -1
        else:
            self._column[k] = self._n_columns
            self._n_columns += 1
        self._steps.append(np.array(rows, dtype=np.int64).reshape(len(rows), -1))
        return len(self._entries) - 1

    def _rebuild_tables(self) -> None:
        lens = np.array([s.shape[0] for s in self._steps], dtype=np.int64)
        self._len = lens
        self._offset = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
        if self._steps:
            self._flat = np.concatenate(self._steps)
        else:
            self._flat = np.zeros((0, len(self._action_names)), dtype=np.int64)

    def _rng_of(self, episode: int) -> np.random.Generator:
        if self._shared_rng is not None:
            return self._shared_rng
        return self._rngs[episode]  # type: ignore[index]

    def _uniforms(self, eps: np.ndarray) -> np.ndarray:
        """One U(0,1) per deciding episode (ascending), each from its episode's stream."""
        if self._shared_rng is not None:
            return self._shared_rng.random(eps.size)
        return np.array([self._rngs[int(e)].random() for e in eps], dtype=np.float64)  # type: ignore[index]

    def _entry_of(self, d: Decision, covers: list[tuple[int, Rule, int]], episode: int) -> int:
        if d.source in ("set", "partial"):
            return int(self._ep_entry.get(episode, self._cur_entry)[d.winner])
        if d.source == "r0":
            e = self._r0_entry.get(d.winner)
            if e is None:
                e = self._r0_entry[d.winner] = self._new_entry(self._engine.r0[d.winner], "r0")
            return e
        if d.source == "cover":
            assert d.new_rule is not None
            e = self._new_entry(d.new_rule, "cover", episode)
            covers.append((episode, d.new_rule, e))
            return e
        return -1

    def _add_covers(self, covers: list[tuple[int, Rule, int]]) -> None:
        """Covering rules join their own episode's current set (at the end of the step)."""
        for ep, rule, e in covers:
            self._ep_covers.setdefault(ep, []).append((rule, e))
            cur = self._ep_entry.get(ep, self._cur_entry)
            self._ep_entry[ep] = np.concatenate([cur, np.array([e], dtype=np.int64)])
            eng = self._ep_engine.get(ep)
            if eng is not None:
                eng.add_rules([rule])
            elif not self._simple:
                self.episode_engine(ep)

    def _own_cover(self, episode: int, state: dict[str, int]) -> int:
        """Entry of the episode's first covering rule that matches ``state``, or -1."""
        for rule, e in self._ep_covers.get(episode, ()):
            if rule.matches(state):
                return e
        return -1

    # -------------------------------------------------------------- stepping

    @property
    def engine(self) -> Engine:
        """The run's shared engine (the problem space; covering rules are per episode)."""
        return self._engine

    def episode_engine(self, episode: int) -> Engine:
        """The engine episode ``episode`` decides with (the shared one plus its covers)."""
        eng = self._ep_engine.get(episode)
        if eng is not None:
            return eng
        covers = self._ep_covers.get(episode)
        if not covers:
            return self._engine
        eng = self._ep_engine[episode] = self._engine.copy()
        eng.add_rules([r for r, _ in covers])
        return eng

    @property
    def pending(self) -> np.ndarray:
        """(B,) bool: the episode is in the middle of an action sequence."""
        return self._pending >= 0

    def step(self, states: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """One match → resolve → act cycle for every active episode.

        Args:
            states: (B, S) int64 readings, columns in ``schema.sensor_names`` order.
            active: (B,) bool; inactive episodes get the default action and no firing.

        Returns:
            (B, A) int64 actions, columns in ``schema.action_names`` order.
        """
        x = np.asarray(states, dtype=np.int64)
        b = self.n_episodes
        if x.shape != (b, len(self._names)):
            raise ValueError(f"states must have shape ({b}, {len(self._names)}), got {x.shape}")
        act = np.ones(b, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if self._trace is not None:
            out = self._step_traced(x, act)
        elif self._simple and (tables := self._engine.matcher.jit_tables()) is not None:
            out = self._step_jit(x, act, tables)
        else:
            out = self._step_numpy(x, act)
        self._t += 1
        return out

    def _go_on(self, act: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Active episodes in the middle of a sequence perform its next action into ``out``;
        returns the episodes that decide this step (active, no sequence pending)."""
        pend = act & (self._pending >= 0) if self._n_pending else None
        if pend is None or not pend.any():
            return np.flatnonzero(act)
        eps = np.flatnonzero(pend)
        e = self._pending[eps]
        out[eps] = self._flat[self._offset[e] + self._pos[eps]]
        self._pos[eps] += 1
        done = self._pos[eps] >= self._len[e]
        self._pending[eps[done]] = -1
        self._n_pending -= int(done.sum())
        return np.flatnonzero(act & ~pend)

    def _default_out(self) -> np.ndarray:
        out = np.empty((self.n_episodes, self._default.size), dtype=np.int64)
        out[:] = self._default
        return out

    def _step_numpy(self, x: np.ndarray, act: np.ndarray) -> np.ndarray:
        """:meth:`step` in numpy: one batched match for the deciding episodes, then the
        covered or frozen ones one by one through :meth:`Engine.decide`."""
        out = self._default_out()
        dec = self._go_on(act, out)
        if dec.size:
            covers: list[tuple[int, Rule, int]] = []
            ent = self._batch_entries(dec, x[dec], covers)
            self._fire(dec, ent, covers, out)
        return out

    def _batch_entries(
        self, dec: np.ndarray, sub: np.ndarray, covers: list[tuple[int, Rule, int]]
    ) -> np.ndarray:
        """The entry each deciding episode ``dec`` (states ``sub``) fires (-1: none)."""
        matcher = self._engine.matcher
        u = None
        if self._engine.config.strategy.draws:
            u = self._uniforms(dec)
            win = matcher.pick_random_batch(matcher.match_mask_batch(sub), u)
        else:
            win = matcher.match_batch(sub)
        ent = np.full(dec.size, -1, dtype=np.int64)
        hit = win >= 0
        ent[hit] = self._cur_entry[win[hit]]
        if self._simple:
            miss = np.flatnonzero(~hit)
            ent[miss] = self._unmatched_entries(dec[miss].tolist(), sub[miss], covers)
            return ent
        # Episodes with covering rules of their own, and the frozen ones.
        own = np.isin(dec, np.fromiter(self._ep_covers, np.int64)) if self._ep_covers else None
        slow = ~hit if own is None else (~hit | own)
        for k in np.flatnonzero(slow).tolist():
            ep = int(dec[k])
            d = self.episode_engine(ep).decide(self._state(sub[k]), self._rng_of(ep), u=_at(u, k))
            ent[k] = self._entry_of(d, covers, ep)
        return ent

    def _step_traced(self, x: np.ndarray, act: np.ndarray) -> np.ndarray:
        """:meth:`step` of a traced single-episode run: :meth:`Engine.decide`, recorded."""
        out = self._default_out()
        seq_entry, seq_info = -1, None
        if act[0] and self._pending[0] >= 0:
            seq_entry = int(self._pending[0])
            seq_info = (int(self._pos[0]) + 1, int(self._len[seq_entry]))
        dec = self._go_on(act, out)
        decision: Decision | None = None
        if dec.size:
            u = self._uniforms(dec) if self._engine.config.strategy.draws else None
            covers: list[tuple[int, Rule, int]] = []
            decision = self.episode_engine(0).decide(
                self._state(x[0]), self._rng_of(0), u=_at(u, 0)
            )
            seq_entry = self._entry_of(decision, covers, 0)
            fired, e = self._fire(dec, np.array([seq_entry], dtype=np.int64), covers, out)
            if fired.any() and self._len[e[0]] > 1:
                seq_info = (1, int(self._len[e[0]]))
        if act[0]:
            self._record(x[0], out[0], decision, seq_entry, seq_info)
        return out

    def _step_jit(self, x: np.ndarray, act: np.ndarray, tables: JitTables) -> np.ndarray:
        """:meth:`step` with the numba kernel (``rulelang._jit.infer_step``) deciding the
        episodes a shared rule matches; the rest exactly as the numpy code."""
        from rulelang import _jit

        b = self.n_episodes
        out = np.empty((b, self._default.size), dtype=np.int64)
        unmatched = np.empty(b, dtype=np.int64)
        n_un, d_pend = _jit.infer_step(
            np.ascontiguousarray(x),
            np.ascontiguousarray(act),
            self._pending,
            self._pos,
            self._flat,
            self._offset,
            self._len,
            self._cur_entry,
            *tables,
            self._firings,
            self._total,
            self._default,
            out,
            unmatched,
        )
        self._n_pending += d_pend
        if n_un:
            eps_un = unmatched[:n_un].copy()
            covers: list[tuple[int, Rule, int]] = []
            ent = self._unmatched_entries(eps_un.tolist(), x[eps_un], covers)
            self._fire(eps_un, ent, covers, out)
        return out

    def _unmatched_entries(
        self, eps: list[int], rows: np.ndarray, covers: list[tuple[int, Rule, int]]
    ) -> np.ndarray:
        """Entries for episodes no shared rule matched (strength strategy), ascending: the
        episode's own covering rule, else the frozen-state answer (R0 or a new cover)."""
        ent = np.full(len(eps), -1, dtype=np.int64)
        for k, ep in enumerate(eps):
            state = self._state(rows[k])
            own_e = self._own_cover(ep, state)
            if own_e < 0:
                d = self._engine.frozen_decision(state, self._rng_of(ep))
                own_e = self._entry_of(d, covers, ep)
            ent[k] = own_e
        return ent

    def _fire(
        self,
        eps_all: np.ndarray,
        ent: np.ndarray,
        covers: list[tuple[int, Rule, int]],
        out: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Book the step's new entries and covers, then fire ``ent[k]`` in ``eps_all[k]``
        (-1: nothing): firings, totals, actions, sequences. Returns (fired, entries)."""
        if len(self._len) != len(self._entries):
            self._rebuild_tables()
        if self._n_columns > self._firings.shape[1]:
            grow = max(self._n_columns, 2 * self._firings.shape[1])
            self._firings = np.pad(self._firings, ((0, 0), (0, grow - self._firings.shape[1])))
        if covers:
            self._add_covers(covers)
        fired = ent >= 0
        eps = eps_all[fired]
        e = ent[fired]
        col = self._column[e]
        own = col >= 0
        # one firing per episode, and a cover belongs to one episode: no repeated index
        self._firings[eps[own], col[own]] += 1
        self._cover_count[e[~own]] += 1
        self._total[eps] += 1
        out[eps] = self._flat[self._offset[e]]
        if self._flat.shape[0] > len(self._entries):  # some entry is a sequence
            long = self._len[e] > 1
            self._pending[eps[long]] = e[long]
            self._pos[eps[long]] = 1
            self._n_pending += int(long.sum())
        return fired, e

    def _state(self, row: np.ndarray) -> dict[str, int]:
        return dict(zip(self._names, row.tolist(), strict=True))

    def _record(
        self,
        row: np.ndarray,
        action: np.ndarray,
        d: Decision | None,
        entry: int,
        seq: tuple[int, int] | None,
    ) -> None:
        assert self._trace is not None
        state = tuple(zip(self._names, row.tolist(), strict=True))
        acts = tuple(zip(self._action_names, action.tolist(), strict=True))
        strategy = self._engine.config.strategy.name
        if d is None:  # a later step of a pending sequence
            k, n = seq if seq is not None else (0, 0)
            self._trace.append(
                TraceStep(
                    self._t,
                    state,
                    (),
                    entry,
                    "sequence",
                    strategy,
                    self._entries[entry].strength,
                    False,
                    f"action {k} of {n} of the rule's sequence; no matching",
                    acts,
                    seq,
                )
            )
            return
        cur = self._ep_entry.get(0, self._cur_entry)
        matching = tuple(int(cur[i]) for i in d.matching)
        strength = d.rule.strength if d.rule is not None else None
        self._trace.append(
            TraceStep(
                self._t,
                state,
                matching,
                entry,
                d.source,
                strategy,
                strength,
                d.tie,
                d.reason,
                acts,
                seq,
            )
        )

    # ------------------------------------------------------------ results

    @property
    def stats(self) -> InferenceStats:
        """A snapshot of the firing statistics so far."""
        return InferenceStats(
            tuple(self._entries),
            tuple(self._origin),
            self._firings[:, : self._n_columns].copy(),
            self._total.copy(),
            tuple(self._entry_episode),
            tuple(self._column[: len(self._entries)].tolist()),
            tuple(self._cover_count[: len(self._entries)].tolist()),
        )

    @property
    def new_rules(self) -> tuple[Rule, ...]:
        """Covering rules made so far, in order."""
        return tuple(r for r, o in zip(self._entries, self._origin, strict=True) if o == "cover")

    @property
    def reintroduced(self) -> tuple[Rule, ...]:
        """R0 rules the frozen-state subtask fired (reintroduction candidates), in order."""
        return tuple(r for r, o in zip(self._entries, self._origin, strict=True) if o == "r0")

    @property
    def trace(self) -> Trace:
        """The per-step records (``trace=True`` runs)."""
        if self._trace is None:
            raise ValueError("this run was not traced (BatchInference(..., trace=True))")
        return self._trace


def _at(u: np.ndarray | None, k: int) -> float | None:
    return None if u is None else float(u[k])
