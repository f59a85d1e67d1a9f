"""`python -m benchmarks [NAME ...] [--quick] [--page FILE | --no-page]`: run the named
benchmarks (default: all); each one that completes writes its section of docs/benchmarks.md."""

from __future__ import annotations

import argparse
import datetime
import importlib
import os
import pkgutil
import platform
import shlex
import sys
import time
from pathlib import Path

import benchmarks
from benchmarks import page
from harness.bench import load_average


def available() -> list[str]:
    """Names of the benchmark modules, bench_<name>.py -> <name>."""
    return sorted(
        m.name[len("bench_") :]
        for m in pkgutil.iter_modules(benchmarks.__path__)
        if m.name.startswith("bench_")
    )


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else what the platform module says."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            models = [line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")]
    except OSError:
        models = []
    return models[0] if models else (platform.processor() or platform.machine())


def machine() -> str:
    """One line: CPU model, cores, load average now, Python version."""
    return (
        f"machine: {cpu_model()} | {os.cpu_count()} cores | {load_average()} | "
        f"{platform.python_implementation()} {platform.python_version()} | {sys.platform}"
    )


def header(
    name: str, quick: bool, revision: str, started: datetime.datetime, load: str, seconds: float
) -> list[str]:
    """The lines that say where a section's figures come from."""
    command = shlex.join(["python", "-m", "benchmarks", name, *(["--quick"] if quick else [])])
    return [
        f"Run {started:%Y-%m-%d %H:%M} UTC: `{command}`, commit {revision}, {seconds:.0f} s.",
        f"Machine: {cpu_model()}, {os.cpu_count()} cores, {load} at the start; "
        f"{platform.python_implementation()} {platform.python_version()}, {sys.platform}.",
    ]


def main() -> int:
    names = available()
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Run benchmarks, print their tables and write each one's section of docs/benchmarks.md.",
    )
    parser.add_argument(
        "names", nargs="*", metavar="NAME", help=f"benchmarks to run (default all: {', '.join(names)})"
    )
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--page",
        type=Path,
        default=page.PAGE,
        metavar="FILE",
        help="the page to write (default docs/benchmarks.md)",
    )
    where.add_argument("--no-page", action="store_true", help="print only; write no page")
    args = parser.parse_args()
    unknown = sorted(set(args.names) - set(names))
    if unknown:
        parser.error(f"unknown benchmark {', '.join(unknown)}; available: {', '.join(names)}")
    if not args.no_page and not args.page.parent.is_dir():
        parser.error(f"--page: {args.page}: folder {args.page.parent} does not exist")
    print(machine())
    revision = page.commit()  # of the code that runs, before a benchmark writes anything
    for name in args.names or names:
        load = load_average()
        print(f"\n=== {name} === ({load} at its start)")
        started, clock = datetime.datetime.now(datetime.timezone.utc), time.perf_counter()
        with page.captured_stdout() as output:
            importlib.import_module(f"benchmarks.bench_{name}").run(quick=args.quick)
        seconds = time.perf_counter() - clock
        print(f"({name}: {seconds:.1f} s)")
        if not args.no_page:
            text = page.section(
                name, header(name, args.quick, revision, started, load, seconds), output.getvalue()
            )
            page.write_section(args.page, name, text)
            print(f"(wrote its section of {args.page})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
