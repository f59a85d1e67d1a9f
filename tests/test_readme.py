"""The README and docs/ as a new user follows them: every Python block runs as written, every
command line of stewart-host, stewart-calib, firmware_sim, stewart-relay and stewart-study is
accepted by the real parser, every `python -m` module exists, and every file of the repository
a command names is there.

Every block runs as written, in order, in a scratch working directory, unless it is preceded
by `<!-- not run: reason -->` (it needs a rig, a camera, root, or many minutes); the command
lines of those are still parsed.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from calibration import cli as calib_cli
from firmware_sim import cli as firmware_cli
from harness.processes import REPO
from host import cli as host_cli
from stewart_common import relay
from stewart_common.cli import parse_cli
from stewart_study import cli as study_cli

DOCUMENTS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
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
#: The bench's python-can-remote port in the documents, replaced by a free one when run.
DOCUMENTED_PORT = "54701"
#: Repository paths a command may name.
TRACKED_PREFIXES = ("examples/", "protocol/", "firmware_sim/", "host/data/")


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


def command_lines(body: str, with_background: bool = False):
    """The commands of a shell block: continuations joined, comments dropped, split at the
    shell's operators (&&, ;, |, &), redirections left out; with `with_background`, as
    (words, whether & sends it to the background)."""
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
                    yield (words, token == "&") if with_background else words
                words = []
            elif token in ("<", ">", ">>", "2>"):
                next(tokens, None)
            else:
                words.append(token)
        if words:
            yield (words, False) if with_background else words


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


def free_port() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return str(probe.getsockname()[1])


def run_block(document: str, line: int, body: str, lang: str, directory: Path) -> None:
    """Run one block as a reader would, in `directory`: a Python block as a script; a shell
    block command by command (`&` in the background, stopped at the end of the block). Every
    command must exit 0."""
    if lang == "python":
        commands = [([sys.executable, "-c", body], False)]
    else:
        port = free_port()
        commands = [
            ([*PROGRAMS[words[0]], *words[1:]] if words[0] in PROGRAMS else words, background)
            for words, background in command_lines(body.replace(DOCUMENTED_PORT, port), with_background=True)
        ]
    started = []
    try:
        for argv, background in commands:
            where = f"{document}:{line}: {' '.join(argv)[:200]}"
            assert argv[0] == sys.executable, (
                f"{where}: not a project command; mark the block <!-- not run: why -->"
            )
            if background:
                started.append(
                    subprocess.Popen(
                        argv,
                        cwd=directory,
                        env=ENV,
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.PIPE,
                        text=True,
                    )
                )
                time.sleep(1.0)  # as a reader waits for a server to listen
                continue
            result = subprocess.run(
                argv, cwd=directory, env=ENV, capture_output=True, text=True, timeout=300, check=False
            )
            assert result.returncode == 0, f"{where}\n{result.stderr[-2000:]}"
    finally:
        for process in started:
            process.send_signal(signal.SIGINT)
        for process in started:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.mark.slow
@pytest.mark.parametrize("document", DOCUMENTS, ids=[d.name for d in DOCUMENTS])
def test_walk_through_the_document(document, tmp_path):
    """Every block not marked `not run` runs, in order, in one working directory (a block may
    use what an earlier one wrote)."""
    directory = workspace(tmp_path)
    for name, line, body, skip, lang in all_blocks(document):
        if not skip and lang in ("python", "sh"):
            run_block(name, line, body, lang, directory)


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
