"""The examples in the user documents run, so the documents cannot rot.

Each document's fenced blocks run in order in one temporary directory (a file an
earlier block writes is there for the later ones). The info string of a block
says what it is:

* ```` ```rule ```` / ```` ```table ```` — a complete rule file (a rule table) that
  ``zeigler check`` must accept. ``file=NAME`` writes it under that name (else an
  ``example-N.rule`` of its own); the flag ``append`` adds the block to the end of
  that file (which an earlier block or command made) instead, as a user editing it
  would; the flag ``canonical`` also demands that ``zeigler fmt --check`` leaves the
  file as it is.
* ```` ```rule-error ```` — a file ``zeigler check`` must reject (exit 2); the next
  block is either ```` ```text ````, exactly what ``zeigler check FILE`` prints (stdout
  and stderr, as a terminal shows them), or a console block that shows it.
* ```` ```console ```` — a shell session: ``$ COMMAND`` lines (``\\`` continues a
  line), each followed by its output. Commands: ``zeigler …`` (run in-process by
  :func:`zeigler.cli.main`, optionally after ``NAME=VALUE`` environment settings),
  ``cat FILE``, ``ls [DIR]``, ``cp SRC DST`` and ``echo $?``. A command must exit 0
  unless the next one is ``echo $?``. The output must match what is shown: trailing
  white space and trailing blank lines aside, ``...`` in a line stands for any text
  within that line, and a line that is only ``...`` for any number of whole lines;
  no output shown means the command must print nothing. ``ls`` compares the names,
  however they are laid out. With the flag ``norun`` the ``zeigler`` command lines are
  only parsed by the command line's argument parser (the options must exist), not
  run — for the long runs a tutorial can only describe.

A document runs in an empty directory, or (``DOCUMENTS``) one holding copies of some
of the repository's folders, e.g. ``rules/``. Blocks with any other info string
(``text`` not after a ``rule-error``, ``python``, none) are prose, and must hold no
rule file and no ``$ zeigler`` session. The rich console of ``show``, ``explain`` and
``--trace`` is 80 columns wide unless a command sets ``COLUMNS``; ``show`` writes 200
columns to anything but a terminal.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from zeigler.cli import build_parser, main
from zeigler.cli._kernels import NOTICE

DOCS = Path(__file__).resolve().parents[2] / "docs"
#: The documents, and the repository folders copied into the directory each one runs in.
DOCUMENTS = {"tutorial.md": (), "language.md": (), "usage.md": ("rules",)}
REPO = DOCS.parent

OPEN = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,})(?P<info>[^`]*)$")
ENV_SETTING = re.compile(r"^[A-Z_][A-Z0-9_]*=")
#: Environment variables that would change what rich prints.
RICH_ENV = ("FORCE_COLOR", "NO_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE", "COLUMNS", "LINES")
#: The checked kinds of block, with the options and flags each may carry (a typo fails).
KINDS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "rule": (frozenset({"file"}), frozenset({"append", "canonical"})),
    "table": (frozenset({"file"}), frozenset({"append", "canonical"})),
    "rule-error": (frozenset({"file"}), frozenset({"append"})),
    "console": (frozenset(), frozenset({"norun"})),
}


class DocExampleError(AssertionError):
    """An example of a document does not do what the document says."""


@dataclass(frozen=True, slots=True)
class Block:
    """One fenced block: its kind (first word of the info string), ``key=value`` options,
    bare flags, its text, and where it starts."""

    kind: str
    options: dict[str, str]
    flags: frozenset[str]
    text: str
    doc: str
    line: int

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def blocks(text: str, doc: str = "<doc>") -> list[Block]:
    """The fenced blocks of a markdown text (indented fences allowed, e.g. in lists)."""
    lines = text.splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = OPEN.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence = m["indent"], m["fence"]
        words = m["info"].split()
        start = i + 1
        i += 1
        body: list[str] = []
        while i < len(lines):
            stripped = lines[i].strip()
            if stripped.startswith(fence) and not stripped.strip("`"):
                break
            line = lines[i]
            body.append(line[len(indent) :] if line.startswith(indent) else line.lstrip())
            i += 1
        else:
            raise DocExampleError(f"{doc}:{start}: fenced block never closed")
        i += 1
        options = dict(w.split("=", 1) for w in words[1:] if "=" in w)
        flags = frozenset(w for w in words[1:] if "=" not in w)
        out.append(
            Block(
                words[0] if words else "",
                options,
                flags,
                "\n".join(body) + "\n" if body else "",
                doc,
                start,
            )
        )
    return out


# ------------------------------------------------------------------------- output matching


def _normal(text: str) -> str:
    lines = [line.rstrip() for line in text.splitlines()]
    while lines and not lines[-1]:
        lines.pop()
    return "".join(line + "\n" for line in lines)


def output_pattern(expected: str) -> re.Pattern[str]:
    """``expected`` as a regular expression: ``...`` is any text within a line, a line
    of just ``...`` any number of lines."""
    parts = []
    for line in _normal(expected).splitlines():
        if line.strip() == "...":
            parts.append(r"(?:[^\n]*\n)*?")
        else:
            parts.append("[^\n]*?".join(re.escape(p) for p in line.split("...")) + r"\n")
    return re.compile("".join(parts))


def check_output(actual: str, expected: str, what: str) -> None:
    if output_pattern(expected).fullmatch(_normal(actual)) is None:
        raise DocExampleError(
            f"{what}: the output is not what the document shows.\n"
            f"--- document\n{_normal(expected)}--- actual\n{_normal(actual)}---"
        )


# ------------------------------------------------------------------------- running commands


@contextlib.contextmanager
def _environment(settings: dict[str, str]) -> Iterator[None]:
    old = {k: os.environ.get(k) for k in (*RICH_ENV, *settings)}
    for k in RICH_ENV:
        os.environ.pop(k, None)
    os.environ["COLUMNS"] = "80"
    os.environ.update(settings)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_zeigler(argv: list[str], env: dict[str, str] | None = None) -> tuple[int, str]:
    """``zeigler ARGV`` in-process: exit status, and stdout and stderr as one stream."""
    buf = io.StringIO()
    with _environment(env or {}), contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse: --help, bad options
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    # numba's one-time compile notice appears only where its cache is cold
    return code, buf.getvalue().replace(NOTICE + "\n", "")


@dataclass(slots=True)
class Command:
    words: list[str]
    expected: str
    line: int


@dataclass(slots=True)
class Session:
    """The commands of one document, run in one directory."""

    cwd: Path
    status: int = 0
    pending: Command | None = field(default=None)

    def run(self, cmd: Command, where: str) -> None:
        words = cmd.words
        if words == ["echo", "$?"]:
            self.pending = None
            check_output(f"{self.status}\n", cmd.expected, where)
            return
        self.settle(where)
        env: dict[str, str] = {}
        while words and ENV_SETTING.match(words[0]):
            k, v = words[0].split("=", 1)
            env[k] = v
            words = words[1:]
        if not words:
            raise DocExampleError(f"{where}: empty command")
        name, args = words[0], words[1:]
        if name == "zeigler":
            code, out = run_zeigler(args, env)
        elif env:
            raise DocExampleError(f"{where}: environment settings only before zeigler")
        elif name == "cat" and len(args) == 1:
            code, out = 0, (self.cwd / args[0]).read_text(encoding="utf-8")
        elif name == "cp" and len(args) == 2:
            shutil.copyfile(self.cwd / args[0], self.cwd / args[1])
            code, out = 0, ""
        elif name == "ls" and len(args) <= 1:
            names = sorted(p.name for p in (self.cwd / (args or ["."])[0]).iterdir())
            code = 0
            out = "".join(n + "\n" for n in names if not n.startswith("."))
            shown = sorted(cmd.expected.split())
            if shown != out.split():
                raise DocExampleError(f"{where}: ls shows {shown}, the directory holds {names}")
            self.status = code
            return
        else:
            raise DocExampleError(f"{where}: the tests cannot run {shlex.join(words)!r}")
        self.status = code
        if code != 0:
            self.pending = cmd
        check_output(out, cmd.expected, where)

    def settle(self, where: str) -> None:
        """A failed command must be followed by ``echo $?``."""
        if self.pending is not None:
            cmd, self.pending = self.pending, None
            raise DocExampleError(
                f"{where}: `{shlex.join(cmd.words)}` (line {cmd.line}) exited with "
                f"{self.status}; show it with `echo $?` if that is meant"
            )


def commands(block: Block) -> list[Command]:
    """The ``$`` lines of a console block with the output below each."""
    out: list[Command] = []
    lines = block.text.splitlines()
    k = 0
    while k < len(lines):
        line = lines[k]
        if not line.startswith("$ "):
            if out:
                out[-1].expected += line + "\n"
                k += 1
                continue
            raise DocExampleError(f"{block.doc}:{block.line + 1 + k}: output before any command")
        number = block.line + 1 + k
        src = line[2:]
        while src.endswith("\\") and k + 1 < len(lines):
            k += 1
            src = src[:-1] + " " + lines[k].strip()
        out.append(Command(shlex.split(src, comments=True), "", number))
        k += 1
    return out


def check_rule_file(name: str, where: str, *, canonical: bool) -> None:
    """``zeigler check NAME`` must pass (and ``fmt --check`` too, when ``canonical``)."""
    code, out = run_zeigler(["check", name])
    if code != 0:
        raise DocExampleError(f"{where}: zeigler check rejects the example:\n{out}")
    if canonical:
        code, out = run_zeigler(["fmt", "--check", name])
        if code != 0:
            raise DocExampleError(f"{where}: not in canonical form (zeigler fmt):\n{out}")


def run_document(text: str, doc: str, workdir: Path) -> int:
    """Run every example of one document in ``workdir``; returns how many blocks ran."""
    old = Path.cwd()
    os.chdir(workdir)
    try:
        return _run_blocks(blocks(text, doc), workdir)
    finally:
        os.chdir(old)


def _run_blocks(bs: list[Block], workdir: Path) -> int:
    session = Session(workdir)
    ran = 0
    auto = 0
    for n, b in enumerate(bs):
        if b.kind in KINDS:
            options, flags = KINDS[b.kind]
            unknown = sorted((set(b.options) - options) | (b.flags - flags))
            if unknown:
                raise DocExampleError(f"{b.where}: unknown in a {b.kind} block: {unknown}")
        if b.kind in ("rule", "table", "rule-error"):
            session.settle(b.where)
            auto += 1
            suffix = ".table" if b.kind == "table" else ".rule"
            name = b.options.get("file", f"example-{auto}{suffix}")
            path = workdir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            if "append" in b.flags:
                if not path.is_file():
                    raise DocExampleError(f"{b.where}: append to {name}, which is not there")
                path.write_text(path.read_text(encoding="utf-8") + b.text, encoding="utf-8")
            else:
                path.write_text(b.text, encoding="utf-8")
            if b.kind == "rule-error":
                nxt = bs[n + 1] if n + 1 < len(bs) else None
                if nxt is None or nxt.kind not in ("text", "console"):
                    raise DocExampleError(
                        f"{b.where}: a rule-error block needs a text or console block after"
                    )
                code, out = run_zeigler(["check", name])
                if code != 2:
                    raise DocExampleError(f"{b.where}: zeigler check exits {code}, not 2:\n{out}")
                if nxt.kind == "text":
                    check_output(out, nxt.text, f"{nxt.where} (zeigler check {name})")
            else:
                check_rule_file(name, b.where, canonical="canonical" in b.flags)
            ran += 1
        elif b.kind == "console":
            for cmd in commands(b):
                where = f"{b.doc}:{cmd.line}"
                if "norun" in b.flags:
                    if cmd.words[:1] != ["zeigler"]:
                        continue
                    code, out = run_zeigler_parse(cmd.words[1:])
                    if code != 0:
                        raise DocExampleError(f"{where}: {shlex.join(cmd.words)}: {out}")
                else:
                    session.run(cmd, where)
            ran += 1
    session.settle("end of document")
    return ran


def run_zeigler_parse(argv: list[str]) -> tuple[int, str]:
    """Only parse ``zeigler ARGV`` (the options must exist and be well-formed)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            build_parser().parse_args(argv)
        except SystemExit as e:
            return (e.code if isinstance(e.code, int) else 2), buf.getvalue()
    return 0, buf.getvalue()


# --------------------------------------------------------------------------------- the tests


@pytest.mark.parametrize("doc", DOCUMENTS)
def test_document_examples(doc: str, tmp_path: Path) -> None:
    text = (DOCS / doc).read_text(encoding="utf-8")
    for folder in DOCUMENTS[doc]:
        shutil.copytree(REPO / folder, tmp_path / folder)
    failure = None
    try:
        ran = run_document(text, f"docs/{doc}", tmp_path)
    except DocExampleError as e:
        failure = str(e)
    if failure is not None:
        pytest.fail(failure, pytrace=False)
    assert ran > 0, f"docs/{doc} has no checked examples"


def test_every_rule_kind_block_is_checked() -> None:
    """No block holds a rule file or a zeigler session under an info string the tests skip."""
    for doc in DOCUMENTS:
        text = (DOCS / doc).read_text(encoding="utf-8")
        bs = blocks(text, f"docs/{doc}")
        for prev, b in zip([None, *bs], bs, strict=False):
            if b.kind not in ("", "text", "sh", "shell", "bash"):
                continue
            if b.kind == "text" and prev is not None and prev.kind == "rule-error":
                continue  # the expected message, checked
            assert not re.search(r"^(species \w+|task \w+|if \(\()", b.text, re.M), (
                f"{b.where}: a rule file in an unchecked block; use ```rule"
            )
            assert not re.search(r"^\$ zeigler", b.text, re.M), (
                f"{b.where}: a zeigler session in an unchecked block; use ```console"
            )


SAMPLE = """\
```rule-error file=bad.rule
if ((speed is [20 10])) then ((change_in_speed is [5]))
```

```text
bad.rule:1:16: empty interval [20 10] for speed: the low end exceeds the high end
    if ((speed is [20 10])) then ((change_in_speed is [5]))
                   ^
1 error in 1 of 1 file
```

```console
$ zeigler check bad.rule
bad.rule:1:16: empty interval ...
...
1 error in 1 of 1 file
$ echo $?
2
$ cp bad.rule worse.rule
$ ls
worse.rule  bad.rule
```
"""


def test_harness_passes_a_true_document(tmp_path: Path) -> None:
    assert run_document(SAMPLE, "sample.md", tmp_path) == 2


@pytest.mark.parametrize(
    ("old", "new", "complaint"),
    [
        ("low end exceeds", "low end is above", "not what the document shows"),
        ("1:16:", "1:15:", "not what the document shows"),
        ("$ echo $?\n2\n", "", "exited with 2"),
        ("$ echo $?\n2", "$ echo $?\n0", "not what the document shows"),
        ("[20 10])) then", "[10 20])) then", "exits 0, not 2"),
        ("worse.rule  bad.rule", "worse.rule", "ls shows"),
        ("$ cp bad.rule", "$ rm bad.rule", "cannot run"),
        ("```text\nbad.rule", "```\nbad.rule", "needs a text or console block"),
        ("rule-error file", "rule file", "rejects the example"),
        ("```console\n", "```console no-run\n", "unknown in a console block: ['no-run']"),
    ],
)
def test_harness_fails_a_false_document(tmp_path: Path, old: str, new: str, complaint: str) -> None:
    assert old in SAMPLE
    with pytest.raises(DocExampleError, match=re.escape(complaint)):
        run_document(SAMPLE.replace(old, new, 1), "sample.md", tmp_path)


def test_norun_blocks_parse_their_options(tmp_path: Path) -> None:
    good = "```console norun\n$ zeigler evolve a.rule --generations 800 --out runs/long\n```\n"
    assert run_document(good, "norun.md", tmp_path) == 1
    with pytest.raises(DocExampleError, match="unrecognized arguments: --generatoins"):
        run_document(good.replace("--generations", "--generatoins"), "norun.md", tmp_path)


@pytest.mark.parametrize(
    ("expected", "actual", "matches"),
    [
        ("a ... c\n", "a b b c\n", True),
        ("a ... c\n", "a b\nb c\n", False),  # ... in a line stays in the line
        ("a\n...\nc\n", "a\nb\nb\nc\n", True),
        ("a\n...\nc\n", "a\nc\n", True),  # a ... line may stand for no lines
        ("a\nc\n", "a\nc   \n\n\n", True),  # trailing white space and blank lines
        ("", "x\n", False),  # nothing shown: nothing printed
        ("a (b) [c]\n", "a (b) [c]\n", True),  # no regular expression syntax
    ],
)
def test_output_pattern(expected: str, actual: str, matches: bool) -> None:
    assert (output_pattern(expected).fullmatch(_normal(actual)) is not None) is matches


def test_blocks_reads_info_strings_and_indented_fences() -> None:
    text = "x\n\n  ```rule file=a.rule canonical\n  if ()\n    then\n  ```\n\n```\nplain\n```\n"
    a, b = blocks(text, "t.md")
    assert (a.kind, a.options, a.flags, a.text, a.line) == (
        "rule",
        {"file": "a.rule"},
        frozenset({"canonical"}),
        "if ()\n  then\n",
        3,
    )
    assert (b.kind, b.text) == ("", "plain\n")
