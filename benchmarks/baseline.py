"""A benchmark's figures on another commit, measured in the same run: the baseline a change is
judged against, under the same load from other jobs.

`side_by_side(function, *args)` runs a module-level measurement function of `benchmarks/` (its
arguments and result JSON) in a subprocess on this checkout and in one on the code of
`BASELINE` (a git worktree of that commit, made once in the temporary directory), alternately.
Both run this checkout's measurement code (benchmarks/ and harness/); only the code it
measures (every other package) comes from the commit, and the subprocess checks that it did. `print_comparison` prints the
figures beside each other with their ratio.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks.timing import print_table

#: The commit the firmware_sim / codec performance work (branch fwperf) started from: v2 with
#: the cantools-only codec and the real-time runtime waking every 1 ms step.
BASELINE = "ae06625540101afacc704d09ffdfd262ad77ca55"

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 1800.0  # s, one measurement in its subprocess

# Runs in the subprocess: argv = code tree, benchmarks folder, module, function, JSON args.
_RUNNER = """
import importlib, importlib.util, json, sys
from pathlib import Path
tree, bench, module, function, args = sys.argv[1:]
for name in ("benchmarks", "harness"):  # the measuring code, from this checkout
    folder = Path(bench).parent / name
    spec = importlib.util.spec_from_file_location(name, folder / "__init__.py", submodule_search_locations=[str(folder)])
    sys.modules[name] = package = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(package)
result = getattr(importlib.import_module(module), function)(*json.loads(args))
packages = {p.name for p in Path(tree).iterdir() if (p / "__init__.py").is_file()} - {"benchmarks", "harness"}
stray = sorted(name for name, m in list(sys.modules.items()) if name.split(".")[0] in packages
               and getattr(m, "__file__", None) and not Path(m.__file__).resolve().is_relative_to(Path(tree).resolve()))
if stray:
    sys.exit(f"measured code not from {tree}: {', '.join(stray)}")
print(json.dumps(result))
"""


def _git(*args: str, cwd: Path = ROOT) -> str:
    done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"git {' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done.stdout.strip()


def checkout(commit: str = BASELINE) -> Path:
    """A clean git worktree of `commit` (detached), made once in the temporary directory."""
    path = Path(tempfile.gettempdir()) / f"stewart-baseline-{commit[:12]}"
    if path.is_dir():
        if _git("rev-parse", "HEAD", cwd=path) == _git("rev-parse", commit) and not _git(
            "status", "--porcelain", cwd=path
        ):
            return path
        _git("worktree", "remove", "--force", str(path))
    _git("worktree", "prune")
    _git("worktree", "add", "--detach", str(path), commit)
    return path


def measure(function: Callable[..., Any], *args: Any, commit: str | None = None) -> Any:
    """`function(*args)` in a fresh Python process on this checkout's code (commit None) or on
    `commit`'s; its JSON result (tuples come back as lists)."""
    tree = ROOT if commit is None else checkout(commit)
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(tree)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    )
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            _RUNNER,
            str(tree),
            str(Path(__file__).parent),
            function.__module__,
            function.__qualname__,
            json.dumps(args),
        ],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or [f"exit status {done.returncode}"]
        raise RuntimeError(f"{function.__qualname__} on {commit or 'this checkout'}: {tail[0]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def side_by_side(
    function: Callable[..., Any], *args: Any, rounds: int = 1, commit: str = BASELINE
) -> tuple[list[Any], list[Any]]:
    """`measure` on this checkout and on `commit`, alternately `rounds` times each:
    (this checkout's results, the commit's results)."""
    now, then = [], []
    for _ in range(rounds):
        now.append(measure(function, *args))
        then.append(measure(function, *args, commit=commit))
    return now, then


def print_comparison(title: str, rows: list[tuple[str, float, float, str]], commit: str = BASELINE) -> None:
    """A table of (figure, baseline value, this checkout's value, format spec) with now/baseline
    (none where a value is missing: NaN)."""
    print_table(
        f"{title} (baseline {commit[:10]}, measured in this run)",
        ("figure", "baseline", "now", "now/baseline"),
        [
            (
                name,
                format(then, spec),
                format(now, spec),
                f"{now / then:.2f}x" if then and math.isfinite(now / then) else "-",
            )
            for name, then, now, spec in rows
        ],
    )
