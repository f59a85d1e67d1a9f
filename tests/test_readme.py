"""The README, docs/ and protocol/SPEC.md as a new user follows them: every Python block runs
as written, every command line of stewart-host, stewart-calib, firmware_sim, stewart-relay and
stewart-study is accepted by the real parser, every `python -m` module exists, and every file of
the repository a command names is there.

Every block runs as written, in order, unless it is preceded by `<!-- not run: reason -->` (it
needs a rig, a camera, root, or many minutes); the command lines of those are still parsed. A
page starts where a reader stands, in the repository, and its walk-through moves to the
README's scratch directory (SCRATCH, of which each page gets a fresh one) before it writes
anything. A comment `# -> VALUE` is what the reader will see: after a Python expression or
print() the value printed, after a shell command (on its line or the next) its output; `..`
stands for any text. docs/development.md states these rules for writers.
"""

from __future__ import annotations

import ast
import importlib.util
import io
import itertools
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
import tokenize
from dataclasses import dataclass
from pathlib import Path

import pytest

from calibration import cli as calib_cli
from firmware_sim import cli as firmware_cli
from harness.bench import free_port
from harness.processes import REPO
from host import cli as host_cli
from stewart_common import relay
from stewart_common.cli import parse_cli
from stewart_study import cli as study_cli

DOCUMENTS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), REPO / "protocol" / "SPEC.md"]
FENCE = re.compile(r"(?:<!-- not run: (?P<skip>[^>]*) -->\n)?```(?P<lang>\w*)\n(?P<body>.*?)```", re.S)
PARSERS = {
    "stewart-host": lambda argv: parse_cli(
        "stewart-host", host_cli.DESCRIPTION, host_cli.COMMANDS, argv, default=host_cli.DEFAULT_COMMAND
    ),
    "stewart-calib": lambda argv: parse_cli("stewart-calib", calib_cli.DESCRIPTION, calib_cli.COMMANDS, argv),
    "firmware_sim": lambda argv: (None, firmware_cli.build_parser().parse_args(argv)),
    "stewart-relay": lambda argv: (None, relay.build_parser().parse_args(argv)),
    "stewart-study": lambda argv: (None, study_cli.build_parser().parse_args(argv)),
}
#: How a step runs a program of the documents without relying on PATH or a shell.
PROGRAMS = {
    "python": [sys.executable],
    "python3": [sys.executable],
    "stewart-host": [sys.executable, "-m", "host"],
    "stewart-calib": [sys.executable, "-m", "calibration"],
    "firmware_sim": [sys.executable, "-m", "firmware_sim"],
    "stewart-relay": [sys.executable, "-m", "stewart_common.relay"],
    "stewart-study": [sys.executable, "-m", "stewart_study"],
}
#: Commands of the documents besides the project's, run as they are (`cd` moves the reader).
SHELL_COMMANDS = ("mkdir", "cp")
#: The bench's python-can-remote port in the documents, replaced by a free one when run.
DOCUMENTED_PORT = "54701"
#: The walk-throughs' scratch directory (README), replaced by one of the test's own when run.
SCRATCH = "/tmp/stewart-demo"
#: What a reader has at hand in the repository, besides the code.
WORKSPACE = ("examples", "protocol", "docs")
#: Repository paths a command may name.
TRACKED_PREFIXES = ("examples/", "protocol/", "firmware_sim/", "host/data/")
#: A claim comment: what the reader will see.
CLAIM = re.compile(r"(?:^|\s)# -> (.*)$")


def all_blocks(document: Path):
    """(document name, line number, body, skip reason or None, language) of its fenced blocks."""
    text = document.read_text(encoding="utf-8")
    for match in FENCE.finditer(text):
        yield (
            document.name,
            text.count("\n", 0, match.start("body")) + 1,
            match["body"],
            match["skip"],
            match["lang"],
        )


def blocks(lang: str):
    """(document, line number, body, skip reason or None) of every fenced block in `lang`."""
    for document in DOCUMENTS:
        for name, line, body, skip, block_lang in all_blocks(document):
            if block_lang == lang:
                yield name, line, body, skip


@dataclass(frozen=True)
class Step:
    """One command of a shell block: its words, whether `&` sends it to the background, and
    what its claim comment says it prints (None: no claim)."""

    words: list[str]
    background: bool = False
    claim: str | None = None


def shell_steps(body: str) -> list[Step]:
    """The commands of a shell block: continuations joined, comments dropped, split at the
    shell's operators (&&, ;, |, &), redirections left out; a `# -> ` claim on a command's
    line, or alone on the line after it, goes with that line's last command."""
    steps: list[Step] = []
    for line in re.sub(r"\\\n\s*", " ", body).splitlines():
        claim = CLAIM.search(line)
        code = line[: claim.start()] if claim else line
        lexer = shlex.shlex(code, posix=True, punctuation_chars=True)
        lexer.commenters = "#"
        lexer.whitespace_split = True
        words: list[str] = []
        tokens = iter(lexer)
        for token in tokens:
            if token in ("&&", "||", ";", "|", "&"):
                if words:
                    steps.append(Step(words, token == "&"))
                words = []
            elif token in ("<", ">", ">>", "2>"):
                next(tokens, None)
            else:
                words.append(token)
        if words:
            steps.append(Step(words))
        if claim:
            assert steps and steps[-1].claim is None, f"a claim with no command of its own: {line}"
            steps[-1] = Step(steps[-1].words, steps[-1].background, claim[1])
    return steps


def command_lines(body: str) -> list[list[str]]:
    """The words of each command of a shell block."""
    return [step.words for step in shell_steps(body)]


def matches(claim: str, text: str) -> bool:
    """Whether `text` is what `claim` says, `..` (or more dots) standing for any text."""
    pattern = ".*?".join(re.escape(part) for part in re.split(r"\.{2,}", claim.strip()))
    return re.fullmatch(pattern, text.strip(), re.S) is not None


#: Runs before a Python block with claims: each claimed statement records what it printed.
CLAIM_RECORDER = """
import json as _json, os as _os
def _claimed(claim, where, text):
    with open(_os.environ["DOC_CLAIMS"], "a", encoding="utf-8") as _out:
        _out.write(_json.dumps([claim, where, text]) + "\\n")
def _claim_printed(claim, where, *values):
    print(*values)
    _claimed(claim, where, " ".join(map(str, values)))
def _claim_value(claim, where, value):
    _claimed(claim, where, repr(value))
"""


class _Claims(ast.NodeTransformer):
    """Each expression statement that ends on a line with a claim becomes a call that records
    what it prints (print(...)) or its value (any other expression)."""

    def __init__(self, claims: dict[int, str], where: str):
        self.claims, self.where = claims, where

    def visit_Expr(self, node: ast.Expr) -> ast.Expr:
        claim = self.claims.pop(node.end_lineno, None)
        if claim is None:
            return node
        value, where = node.value, f"{self.where}+{node.end_lineno - 1}"
        printing = isinstance(value, ast.Call) and getattr(value.func, "id", None) == "print"
        assert not (printing and value.keywords), f"{where}: a claimed print() takes no keywords"
        call = ast.Call(
            ast.Name("_claim_printed" if printing else "_claim_value", ast.Load()),
            [ast.Constant(claim), ast.Constant(where), *(value.args if printing else [value])],
            [],
        )
        return ast.copy_location(ast.Expr(call), node)


def checked_python(body: str, where: str) -> str:
    """The block as it runs: its claims turned into records of what it printed."""
    claims = {
        token.start[0]: CLAIM.search(token.string)[1]
        for token in tokenize.generate_tokens(io.StringIO(body).readline)
        if token.type == tokenize.COMMENT and CLAIM.search(token.string)
    }
    if not claims:
        return body
    tree = _Claims(claims, where).visit(ast.parse(body))
    assert not claims, f"{where}: claims on lines that end no expression: {sorted(claims)}"
    return CLAIM_RECORDER + ast.unparse(ast.fix_missing_locations(tree))


def check_claims(claims: list[tuple[str, str, str]]) -> None:
    """Each (claim, where, what was printed) holds."""
    for claim, where, text in claims:
        assert matches(claim, text), f"{where}: the comment says {claim!r}, but it printed {text!r}"


def workspace(directory: Path) -> Path:
    """A reader's repository: the files a page names at hand, what a block writes kept out of
    the real one."""
    directory.mkdir()
    for name in WORKSPACE:
        (directory / name).symlink_to(REPO / name)
    return directory


ENV = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
PYTHON_BLOCKS = list(blocks("python"))
COMMANDS = [(doc, line, words) for doc, line, body, _ in blocks("sh") for words in command_lines(body)]


def test_the_documents_have_examples():
    assert len(PYTHON_BLOCKS) >= 4 and len(COMMANDS) >= 40


def run_block(
    document: str, line: int, body: str, lang: str, directory: Path, scratch: Path, env: dict
) -> Path:
    """Run one block as a reader would, in `directory`: a Python block as a script; a shell
    block command by command (`&` in the background, stopped at the end of the block). Every
    command must exit 0 and print what its claim says. Returns where the reader is after it."""
    body = body.replace(SCRATCH, str(scratch))
    claims_file = scratch.with_name("claims.jsonl")
    if lang == "python":
        claims_file.unlink(missing_ok=True)
        steps = [Step([sys.executable, "-c", checked_python(body, f"{document}:{line}")])]
        env = dict(env, DOC_CLAIMS=str(claims_file))
    else:
        port = str(free_port())
        steps = [
            Step([*PROGRAMS.get(s.words[0], s.words[:1]), *s.words[1:]], s.background, s.claim)
            for s in shell_steps(body.replace(DOCUMENTED_PORT, port))
        ]
    started = []
    try:
        for step in steps:
            argv = step.words
            where = f"{document}:{line}: {' '.join(argv)[:200]}"
            if argv[0] == "cd":
                directory = directory / argv[1]
                assert directory.is_dir(), f"{where}: no such directory"
                continue
            assert argv[0] == sys.executable or argv[0] in SHELL_COMMANDS, (
                f"{where}: not a project command; mark the block <!-- not run: why -->"
            )
            if step.background:
                assert step.claim is None, f"{where}: a claim on a command sent to the background"
                started.append(
                    subprocess.Popen(
                        argv,
                        cwd=directory,
                        env=env,
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.PIPE,
                        text=True,
                    )
                )
                time.sleep(1.0)  # as a reader waits for a server to listen
                continue
            result = subprocess.run(
                argv, cwd=directory, env=env, capture_output=True, text=True, timeout=300, check=False
            )
            assert result.returncode == 0, f"{where}\n{result.stderr[-2000:]}"
            if step.claim is not None:
                check_claims([(step.claim, where, result.stdout)])
        if lang == "python" and claims_file.exists():
            check_claims(
                [tuple(json.loads(row)) for row in claims_file.read_text(encoding="utf-8").splitlines()]
            )
    finally:
        for process in started:
            process.send_signal(signal.SIGINT)
        for process in started:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    return directory


@pytest.mark.slow
@pytest.mark.parametrize("document", DOCUMENTS, ids=[d.name for d in DOCUMENTS])
def test_walk_through_the_document(document, tmp_path):
    """Every block not marked `not run` runs, in order (a block may use what an earlier one
    wrote), from the reader's repository into the scratch directory; nothing is written in
    the repository."""
    directory, scratch = workspace(tmp_path / "repository"), tmp_path / "scratch"
    env = dict(ENV, STEWART_HOST_SERVER_FILE=str(tmp_path / "server.json"))  # this page's serve only
    for name, line, body, skip, lang in all_blocks(document):
        if not skip and lang in ("python", "sh"):
            directory = run_block(name, line, body, lang, directory, scratch, env)
    assert sorted(os.listdir(tmp_path / "repository")) == sorted(WORKSPACE), (
        f"{document.name}: a block wrote into the repository, not into {SCRATCH}"
    )


def written_names(document: Path) -> set[str]:
    """The files a page's blocks write: the `--out*` values of its commands and the file names
    its code saves, writes or opens."""
    names = set()
    for _, _, body, _, lang in all_blocks(document):
        if lang == "sh":
            for words in command_lines(body):
                names |= {value for option, value in itertools.pairwise(words) if option.startswith("--out")}
        names |= set(re.findall(r"(?:save_\w+|write_\w+|open)\([^()]*?[\"']([\w.-]+\.\w+)[\"']", body))
    return names


def test_no_two_pages_write_one_file_name():
    """The walk-throughs share the one scratch directory, so a file name is one thing on every
    page (`true.yaml` was the seed-1 rig in the README and the lab rig in calibration.md)."""
    writers: dict[str, set[str]] = {}
    for document in DOCUMENTS:
        for name in written_names(document):
            writers.setdefault(name, set()).add(document.name)
    assert len(writers) >= 10, f"written_names no longer sees the pages' outputs: {sorted(writers)}"
    shared = {name: sorted(pages) for name, pages in writers.items() if len(pages) > 1}
    assert not shared, shared


def test_claims_are_compared_with_what_is_printed():
    code = checked_python("x = 2\nprint(x, x + 1)  # -> 2 3\n[x] * 2  # -> [2, ..]\ny = x\n", "doc.md:1")
    assert "_claim_printed('2 3', 'doc.md:1+1', x, x + 1)" in code
    assert "_claim_value('[2, ..]', 'doc.md:1+2', [x] * 2)" in code
    assert matches("[2, ..]", "[2, 2]") and matches("{'a': .., 'b': 2}", "{'a': [1], 'b': 2}\n")
    assert not matches("False", "True") and not matches("{'reachable': False, ..}", "{'reachable': True}")
    (step,) = shell_steps("stewart-host ik --pose 0,0,0,0,0,0 \\\n    --json\n# -> {..}\n")
    assert step.words[-1] == "--json" and step.claim == "{..}"
    with pytest.raises(AssertionError, match="end no expression"):
        checked_python("for i in range(2):  # -> 0\n    pass\n", "doc.md:1")


@pytest.mark.parametrize("document, line, words", COMMANDS, ids=[f"{d}:{n}:{w[0]}" for d, n, w in COMMANDS])
def test_command_line_is_accepted(document, line, words, capsys):
    program, argv = words[0], words[1:]
    if program == "python" and argv[:1] == ["-m"]:
        assert importlib.util.find_spec(argv[1].split(".")[0]) is not None, (
            f"{document}:{line}: no module {argv[1]}"
        )
    elif program in PARSERS:
        try:
            _, args = PARSERS[program](argv)
        except SystemExit as exc:
            assert exc.code == 0, f"{document}:{line}: {' '.join(words)}\n{capsys.readouterr().err}"
        else:
            assert args is not None, f"{document}:{line}: {' '.join(words)}\n{capsys.readouterr().err}"
    for word in words:
        for value in word.split("=")[-1].split(","):
            if value.startswith(TRACKED_PREFIXES) and "*" not in value:
                assert (REPO / value).exists(), f"{document}:{line}: {value} does not exist"


def test_benchmark_names_in_the_documents_exist():
    from benchmarks.__main__ import available

    named = {
        w
        for _, _, words in COMMANDS
        if words[:3] == ["python", "-m", "benchmarks"]
        for w in words[3:]
        if not w.startswith("-")
    }
    text = "\n".join(d.read_text(encoding="utf-8") for d in DOCUMENTS)
    named |= set(re.findall(r"python -m benchmarks ([a-z_]+)", text))
    assert named <= set(available()), named - set(available())


def test_readme_quick_start_is_the_test_command():
    """The README's test command is the one .ci/run runs."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8")
    command = re.search(r"pip install -e '\.\[test\]' && (python -m pytest[^\n`]*)", readme)
    assert command, "README: no test command"
    assert command[1].strip() in ci, f".ci/run does not run {command[1]!r}"


def test_paths_exist_in_a_fresh_checkout():
    """Files the documents cite exist, and are tracked by git (not just present here)."""
    tracked = set(
        subprocess.run(
            ["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=False
        ).stdout.split()
    )
    if not tracked:
        pytest.skip("not a git checkout")
    cited = set()
    for document in DOCUMENTS:
        cited |= set(
            re.findall(r"`((?:examples|protocol|docs|benchmarks)/[\w./-]+\.\w+)`", document.read_text())
        )
    missing = sorted(path for path in cited if path not in tracked and not Path(REPO, path).is_dir())
    assert not missing, missing
