"""docs/benchmarks.md, the one home of every measured figure: each benchmark run writes its
section there (date, command, commit, machine and load, then what it printed), replacing the
one of its previous run, so the page cannot disagree with what the benchmarks measure."""

from __future__ import annotations

import contextlib
import fcntl
import io
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

from stewart_common.files import atomic_write_text, read_text

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "benchmarks.md"


def begin_marker(name: str) -> str:
    return f"<!-- benchmark {name}: written by python -m benchmarks {name}; edits here are replaced -->"


def end_marker(name: str) -> str:
    return f"<!-- end of benchmark {name} -->"


def section(name: str, header: list[str], output: str) -> str:
    """The text between and including a benchmark's markers: its header lines, then its
    output as a text block."""
    lines = [begin_marker(name), "", *header, "", "```text", output.strip("\n"), "```", "", end_marker(name)]
    return "\n".join(lines)


def replace_section(page: str, name: str, text: str) -> str:
    """`page` with benchmark `name`'s section (markers included) replaced by `text`, or, when
    it has none yet, with `text` appended under a heading of its own."""
    pattern = re.compile(re.escape(begin_marker(name)) + r".*?" + re.escape(end_marker(name)), re.S)
    if pattern.search(page):
        return pattern.sub(lambda _: text, page, count=1)
    return f"{page.rstrip()}\n\n## {name}\n\n{text}\n"


def commit() -> str:
    """The checkout's short commit, '(with local changes)' when files other than this page
    differ from it; 'unknown' outside a git checkout."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        changes = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                f":!{PAGE.relative_to(ROOT)}",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{head} (with local changes)" if changes else head


def write_section(page: Path, name: str, text: str) -> None:
    """Replace benchmark `name`'s section of `page` (created if missing), atomically and under
    a lock on its folder, so that benchmarks run side by side do not undo each other."""
    folder = os.open(page.parent, os.O_RDONLY)
    try:
        fcntl.flock(folder, fcntl.LOCK_EX)
        current = read_text(page) if page.exists() else "# Benchmarks\n"
        atomic_write_text(page, replace_section(current, name, text))
    finally:
        os.close(folder)


class _Tee(io.TextIOBase):
    """A text stream that writes to two others."""

    def __init__(self, first, second):
        self.first, self.second = first, second

    def write(self, text: str) -> int:
        self.first.write(text)
        self.second.write(text)
        return len(text)

    def flush(self) -> None:
        self.first.flush()


@contextlib.contextmanager
def captured_stdout() -> Iterator[io.StringIO]:
    """What is printed inside the block, still printed, and kept in the StringIO yielded."""
    kept = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, kept)):
        yield kept
