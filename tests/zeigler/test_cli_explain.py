"""`zeigler explain`: matches and winners per state, positioned errors, agreement with evolution."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from robotsim.streams import EpisodeStreams
from rulelang.ast import Action, Condition, Rule, RuleSet, Setting
from rulelang.printer import format_rule_set
from zeigler.cli import main
from zeigler.controller import RuleController
from zeigler.robot_schema import robot_schema
from zeigler.robot_task import default_engine_config

RULES = """\
# three rules
if ((speed is [30])
    (asonar_1 is [100 150])   # close
    (asonar_3 is 220))
then ((change_in_angle is [10]) (change_in_speed is [-5]))
strength 0.75

if ((speed is [0 40]))
then ((change_in_speed is [5]))
strength 0.75

if ((asonar_1 is [0 50]))
then ((change_in_angle is [-10]))
and then ((change_in_angle is [10]))
strength 0.9
"""


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["explain", *args])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def rule_file(tmp_path: Path) -> Path:
    p = tmp_path / "r.rule"
    p.write_text(RULES)
    return p


def test_json_reports_winner_and_matching_lines(rule_file: Path) -> None:
    code, out, _ = run_cli(
        [
            str(rule_file),
            "--state",
            "speed=30 asonar_1=100 asonar_3=220",
            "--state",
            "speed=35, asonar_1=20",
            "--json",
        ]
    )
    assert code == 0
    first, second = (json.loads(line) for line in out.splitlines())
    assert first["winner_line"] == 2 and first["matching_lines"] == [2, 8]
    assert first["tie"] is True and "broken by order" in first["reason"]
    assert first["action"] == {"change_in_speed": -5, "change_in_angle": 10}
    assert second["winner_line"] == 12 and second["matching_lines"] == [8, 12]


def test_specificity_strategy_changes_the_winner(tmp_path: Path) -> None:
    p = tmp_path / "spec.rule"
    p.write_text(
        "if ((speed is [0 40])) then ((change_in_speed is [5])) strength 0.9\n"
        "if ((speed is [30]) (asonar_1 is [0 50])) then ((change_in_speed is [-5])) strength 0.1\n"
    )
    lines = {
        strategy: json.loads(
            run_cli([str(p), "--state", "speed=30 asonar_1=20", "--strategy", strategy, "--json"])[
                1
            ]
        )["winner_line"]
        for strategy in ("strength", "specificity")
    }
    assert lines == {"strength": 1, "specificity": 2}


def test_random_strategy_is_seeded(rule_file: Path) -> None:
    args = [str(rule_file), "--strategy", "random", "--json"]
    args += ["--state", "speed=30 asonar_1=40"] * 12
    lines = [
        [json.loads(x)["winner_line"] for x in run_cli([*args, "--seed", str(s)])[1].splitlines()]
        for s in (1, 1, 2)
    ]
    assert lines[0] == lines[1] and set(lines[0]) <= {8, 12}
    assert lines[0] != lines[2] or len(set(lines[2])) == 2


def test_states_file_missing_sensors_and_no_match(rule_file: Path, tmp_path: Path) -> None:
    states = tmp_path / "s.jsonl"
    states.write_text('{"asonar_1": 20}\n\n{"speed": 30}\n{"o_s_1": 220}\n')
    code, out, _ = run_cli([str(rule_file), "--states", str(states), "--json"])
    assert code == 0
    got = [json.loads(x) for x in out.splitlines()]
    # rules on a missing sensor do not match; a state nothing matches has no winner
    assert [g["winner_line"] for g in got] == [12, 8, None]
    assert got[2]["matching_lines"] == [] and got[2]["action"] is None


def test_human_output_shows_source_and_reason(rule_file: Path) -> None:
    code, out, _ = run_cli(
        [str(rule_file), "--state", "speed=30 asonar_1=100 asonar_3=220", "--state", "o_s_1=0"]
    )
    assert code == 0
    assert "\x1b[" not in out  # not a terminal: no escape codes
    assert "state 1: speed=30 asonar_1=100 asonar_3=220" in out
    assert f"fires {rule_file}:2" in out and "tie with rule at line 8 broken by order" in out
    assert "if ((speed is [30])" in out and "# close" not in out
    assert "no rule matches this state" in out


@pytest.mark.parametrize(
    ("state", "where", "message"),
    [
        ("speed=30 asonar_x=100", "--state:1:10:", "unknown sensor 'asonar_x'"),
        ("speed=31", "--state:1:7:", "31 is not in the domain of speed"),
        ("speed", "--state:1:1:", "expected NAME=VALUE"),
        ("speed=fast", "--state:1:7:", "must be an integer"),
        ("speed=5 speed=10", "--state:1:9:", "given twice"),
    ],
    ids=["unknown", "off-grid", "no-equals", "not-int", "twice"],
)
def test_bad_state_strings(rule_file: Path, state: str, where: str, message: str) -> None:
    code, out, err = run_cli([str(rule_file), "--state", state])
    assert code == 2 and out == ""
    assert err.startswith(where) and message in err


@pytest.mark.parametrize(
    ("line", "where", "message"),
    [
        ('{"speed": 30,, }', ":2:14:", "bad JSON"),
        ('{"speed": 30, "o_sr_3": 5}', ":2:15:", "did you mean o_s_3?"),
        ('{"asonar_1": 5}', ":2:14:", "5 is not in the domain of asonar_1"),
        ('{"speed": 7.5}', ":2:11:", "must be an integer"),
        ('{"speed": true}', ":2:11:", "must be an integer"),
        ("[1, 2]", ":2:1:", "expected a JSON object"),
    ],
    ids=["json", "unknown", "off-domain", "float", "bool", "array"],
)
def test_bad_states_file(
    rule_file: Path, tmp_path: Path, line: str, where: str, message: str
) -> None:
    states = tmp_path / "bad.jsonl"
    states.write_text('{"speed": 30}\n' + line + "\n")
    code, out, err = run_cli([str(rule_file), "--states", str(states)])
    assert code == 2 and out == ""
    assert err.startswith(f"{states}{where}") and message in err


def test_needs_a_state_and_a_readable_file(rule_file: Path, tmp_path: Path) -> None:
    code, _, err = run_cli([str(rule_file)])
    assert code == 2 and "--state" in err
    code, _, err = run_cli([str(tmp_path / "none.rule"), "--state", "speed=0"])
    assert code == 2 and "no such file" in err
    bad = tmp_path / "bad.rule"
    bad.write_text("if ((speed is [31])) then ((change_in_speed is [5]))\n")
    code, _, err = run_cli([str(bad), "--state", "speed=0"])
    assert code == 2 and f"{bad}:1:" in err


def test_file_with_its_own_schema(tmp_path: Path) -> None:
    p = tmp_path / "own.rule"
    p.write_text(
        "sensor heat 0..100 step 10\naction fan 0 1\n\n"
        "if ((heat is [50 100])) then ((fan is [1])) strength 0.5\n"
    )
    code, out, _ = run_cli([str(p), "--state", "heat=60", "--json"])
    assert code == 0 and json.loads(out)["winner_line"] == 4
    code, _, err = run_cli([str(p), "--state", "speed=0"])
    assert code == 2 and "unknown sensor 'speed'" in err


# -------------------------------------------- agreement with evolution's engine

SCHEMA = robot_schema()


def _random_rules(g: np.random.Generator, n: int, p: float) -> list[Rule]:
    rules = []
    for _ in range(n):
        conds = []
        for var in SCHEMA.sensors:
            if g.random() < p:
                vals = var.domain.values
                i, j = sorted(g.integers(len(vals), size=2).tolist())
                conds.append(Condition(var.name, vals[i], vals[j]))
        sets = tuple(
            Setting(a.name, int(g.choice(a.domain.values)))
            for a in SCHEMA.actions
            if g.random() < 0.7
        ) or (Setting("change_in_speed", 0),)
        rules.append(Rule(tuple(conds), (Action(sets),), float(g.choice([0.0, 0.25, 0.5, 1.0]))))
    return rules


def _random_states(g: np.random.Generator, b: int) -> np.ndarray:
    cols = []
    for var in SCHEMA.sensors:
        vals = np.asarray(var.domain.values, dtype=np.int64)
        cols.append(vals[g.integers(len(vals), size=b)])
    return np.stack(cols, axis=1)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_rules=st.integers(0, 40),
    p=st.sampled_from([0.1, 0.25, 0.4]),
    strategy=st.sampled_from(["strength", "specificity", "random"]),
)
def test_explain_agrees_with_the_evolution_engine(
    seed: int, n_rules: int, p: float, strategy: str
) -> None:
    g = np.random.default_rng(seed)
    rules = _random_rules(g, n_rules, p)
    x = _random_states(g, 16)
    names = SCHEMA.sensor_names
    with tempfile.TemporaryDirectory() as d:
        rf, sf = Path(d) / "r.rule", Path(d) / "s.jsonl"
        text = format_rule_set(RuleSet(tuple(rules)))
        rf.write_text(text)
        sf.write_text(
            "".join(json.dumps(dict(zip(names, r, strict=True))) + "\n" for r in x.tolist())
        )
        code, out, err = run_cli(
            [str(rf), "--states", str(sf), "--strategy", strategy, "--seed", str(seed), "--json"]
        )
    assert code == 0, err
    got = [json.loads(line) for line in out.splitlines()]
    lines = text.splitlines()
    starts = [k + 1 for k, ln in enumerate(lines) if ln.startswith("if ")]
    assert len(starts) == len(rules)

    # The engine evolution uses: RuleController -> BatchInference, one step for all states.
    cfg = dataclasses.replace(default_engine_config("combined"), strategy=strategy)
    ctl = RuleController(rules, rules, SCHEMA, cfg)
    g = np.random.default_rng(seed)
    ctl.reset(EpisodeStreams.of([g] * len(x)))  # one stream, drawn in episode order
    ctl.act(x, np.ones(len(x), dtype=bool))
    stats = ctl.stats
    matched = sum(row["winner_line"] is not None for row in got)
    event(f"matched {'none' if not matched else 'all' if matched == len(got) else 'some'}")
    for k, row in enumerate(got):
        (fired,) = np.flatnonzero(stats.firings[k])
        if stats.origin[fired] == "set":
            assert row["winner_line"] == starts[fired]
            assert row["winner"] == fired
        else:  # frozen: evolution covers, explain reports no winner
            assert stats.origin[fired] == "cover"
            assert row["winner_line"] is None and row["matching_lines"] == []
        assert all(rules[(starts.index(ln))].matches(row["state"]) for ln in row["matching_lines"])
