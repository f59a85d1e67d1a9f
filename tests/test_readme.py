"""The README and docs/ as a new user follows them: every Python block runs as written, every
command line of stewart-host, stewart-calib and firmware_sim is accepted by the real parser,
every `python -m` module exists, and every file of the repository a command names is there.

A block preceded by `<!-- not run: reason -->` is not executed (it needs a rig, a camera or
minutes); its command lines are still parsed.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from calibration import cli as calib_cli
from common.cli import parse_cli
from firmware_sim import cli as firmware_cli
from harness.processes import REPO
from host import cli as host_cli

DOCUMENTS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
FENCE = re.compile(r"(?:<!-- not run: (?P<skip>[^>]*) -->\n)?```(?P<lang>\w*)\n(?P<body>.*?)```", re.S)
PARSERS = {
    "stewart-host": lambda argv: parse_cli("stewart-host", host_cli.DESCRIPTION, host_cli.COMMANDS, argv,
                                           default=host_cli.DEFAULT_COMMAND),
    "stewart-calib": lambda argv: parse_cli("stewart-calib", calib_cli.DESCRIPTION, calib_cli.COMMANDS, argv),
    "firmware_sim": lambda argv: (None, firmware_cli.build_parser().parse_args(argv)),
}
#: Commands quick and local enough to run in a walk-through (program, sub-command).
QUICK = {("stewart-host", "ik"), ("stewart-host", "fk"), ("stewart-host", "measure"), ("stewart-calib", "board")}
#: How a step runs an installed program without relying on PATH.
PROGRAMS = {"python": [sys.executable], "stewart-host": [sys.executable, "-m", "host"],
            "stewart-calib": [sys.executable, "-m", "calibration"]}
#: Repository paths a command may name.
TRACKED_PREFIXES = ("examples/", "protocol/", "firmware_sim/", "host/data/")


def all_blocks(document: Path):
    """(document name, line number, body, skip reason or None, language) of its fenced blocks."""
    text = document.read_text(encoding="utf-8")
    for match in FENCE.finditer(text):
        yield document.name, text.count("\n", 0, match.start("body")) + 1, match["body"], match["skip"], match["lang"]


def blocks(lang: str):
    """(document, line number, body, skip reason or None) of every fenced block in `lang`."""
    for document in DOCUMENTS:
        for name, line, body, skip, block_lang in all_blocks(document):
            if block_lang == lang:
                yield name, line, body, skip


def command_lines(body: str):
    """The commands of a shell block: continuations joined, comments dropped, split at the
    shell's operators (&&, ;, |, &), redirections left out."""
    joined = re.sub(r"\\\n\s*", " ", body)
    for line in joined.splitlines():
        lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
        lexer.commenters = "#"
        lexer.whitespace_split = True
        words: list[str] = []
        tokens = iter(lexer)
        for token in tokens:
            if token in ("&&", "||", ";", "|", "&"):
                if words:
                    yield words
                words = []
            elif token in ("<", ">", ">>", "2>"):
                next(tokens, None)
            else:
                words.append(token)
        if words:
            yield words


def workspace(directory: Path) -> Path:
    """A user's working directory: the repository's files at hand, what a block writes kept
    out of the repository."""
    for name in ("examples", "protocol", "docs"):
        (directory / name).symlink_to(REPO / name)
    return directory


ENV = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
PYTHON_BLOCKS = list(blocks("python"))
COMMANDS = [(doc, line, words) for doc, line, body, _ in blocks("sh") for words in command_lines(body)]


def test_the_documents_have_examples():
    assert len(PYTHON_BLOCKS) >= 4 and len(COMMANDS) >= 40


def steps(document: Path):
    """What a reader of `document` runs in order on a laptop: each Python block (not marked
    `not run`) and each quick, local command of its shell blocks, as (line, argv)."""
    for name, line, body, skip, lang in all_blocks(document):
        if skip:
            continue
        if lang == "python":
            yield line, [sys.executable, "-c", body]
        elif lang == "sh":
            for words in command_lines(body):
                if words[:2] == ["python", "-c"] or tuple(words[:2]) in QUICK:
                    yield line, PROGRAMS[words[0]] + words[1:]


@pytest.mark.parametrize("document", DOCUMENTS, ids=[d.name for d in DOCUMENTS])
def test_walk_through_the_document(document, tmp_path):
    """Every step runs, in order, in one working directory (a step may use what an earlier one
    wrote), and exits 0."""
    directory = workspace(tmp_path)
    for line, argv in steps(document):
        result = subprocess.run(argv, cwd=directory, env=ENV, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, f"{document.name}:{line}: {' '.join(argv)[:200]}\n{result.stderr[-2000:]}"


@pytest.mark.parametrize("document, line, words", COMMANDS, ids=[f"{d}:{n}:{w[0]}" for d, n, w in COMMANDS])
def test_command_line_is_accepted(document, line, words, capsys):
    program, argv = words[0], words[1:]
    if program == "python" and argv[:1] == ["-m"]:
        assert importlib.util.find_spec(argv[1].split(".")[0]) is not None, f"{document}:{line}: no module {argv[1]}"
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
    named = {w for _, _, words in COMMANDS if words[:3] == ["python", "-m", "benchmarks"] for w in words[3:]
             if not w.startswith("-")}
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
    tracked = set(subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True).stdout.split())
    if not tracked:
        pytest.skip("not a git checkout")
    cited = set()
    for document in DOCUMENTS:
        cited |= set(re.findall(r"`((?:examples|protocol|docs|benchmarks)/[\w./-]+\.\w+)`", document.read_text()))
    missing = sorted(path for path in cited if path not in tracked and not Path(REPO, path).is_dir())
    assert not missing, missing
