"""docs/benchmarks.md is written by the benchmarks: a run replaces its own section, and only
its own; the page in the repository has a section for every benchmark."""

from __future__ import annotations

import subprocess
import sys

from hypothesis import given
from hypothesis import strategies as st

from benchmarks import page
from benchmarks.__main__ import available
from harness.processes import REPO

NAMES = st.sampled_from(["kinematics", "vision", "loop"])
#: Hand-written text around the sections: anything but the markers themselves.
PROSE = st.text(st.characters(blacklist_categories=("Cs",)), max_size=80).filter(lambda t: "<!--" not in t)


def _section(name: str, output: str) -> str:
    return page.section(name, [f"Run of {name}."], output)


@given(st.lists(st.tuples(NAMES, st.text(max_size=40)), min_size=1, max_size=8), PROSE)
def test_each_section_holds_its_last_run_and_the_prose_stays(runs, prose):
    text = f"# Benchmarks\n\n{prose}\n"
    for name, output in runs:
        text = page.replace_section(text, name, _section(name, output))
    last = dict(runs)
    for name, output in last.items():
        assert text.count(page.begin_marker(name)) == 1 and text.count(page.end_marker(name)) == 1
        assert _section(name, output) in text
    assert text.startswith(f"# Benchmarks\n\n{prose}".rstrip())  # a new section may take trailing blanks


def test_a_new_section_gets_a_heading_and_an_old_one_keeps_its_place():
    text = page.replace_section("# B\n\nintro\n", "vision", _section("vision", "1 ms"))
    text = page.replace_section(text, "kinematics", _section("kinematics", "2 µs"))
    text = page.replace_section(text, "vision", _section("vision", "3 ms"))
    assert text.index("## vision") < text.index("3 ms") < text.index("## kinematics") < text.index("2 µs")
    assert "1 ms" not in text


def test_a_run_writes_its_section_with_where_its_figures_come_from(tmp_path):
    target = tmp_path / "benchmarks.md"
    target.write_text("# Benchmarks\n\nprose kept\n", encoding="utf-8")
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "kinematics", "--quick", "--page", str(target)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    written = target.read_text(encoding="utf-8")
    assert written.startswith("# Benchmarks\n\nprose kept\n")
    assert "`python -m benchmarks kinematics --quick`, commit " in written
    assert " cores, load " in written and "Machine: " in written
    assert "Inverse kinematics" in written and "IK batched" in written  # what it printed


def test_the_page_has_a_section_for_every_benchmark():
    text = (REPO / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    for name in available():
        assert text.count(page.begin_marker(name)) == 1, name
        assert text.count(page.end_marker(name)) == 1, name
