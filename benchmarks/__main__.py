"""`python -m benchmarks [NAME ...] [--quick]`: run the named benchmarks (default: all)."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import platform
import sys
import time

import benchmarks


def available() -> list[str]:
    """Names of the benchmark modules, bench_<name>.py -> <name>."""
    return sorted(
        m.name[len("bench_") :]
        for m in pkgutil.iter_modules(benchmarks.__path__)
        if m.name.startswith("bench_")
    )


def load_average() -> str:
    """'load average 1.95 2.19 1.59' (1, 5, 15 min), or 'load average unknown'."""
    try:
        return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        return "load average unknown"


def machine() -> str:
    """One line: CPU model (/proc/cpuinfo), cores, load average now, Python version."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            models = [line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")]
    except OSError:
        models = []
    cpu = models[0] if models else (platform.processor() or platform.machine())
    return (
        f"machine: {cpu} | {os.cpu_count()} cores | {load_average()} | {platform.python_implementation()} "
        f"{platform.python_version()} | {sys.platform}"
    )


def main() -> int:
    names = available()
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description="Run benchmarks and print tables."
    )
    parser.add_argument(
        "names", nargs="*", metavar="NAME", help=f"benchmarks to run (default all: {', '.join(names)})"
    )
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    args = parser.parse_args()
    unknown = sorted(set(args.names) - set(names))
    if unknown:
        parser.error(f"unknown benchmark {', '.join(unknown)}; available: {', '.join(names)}")
    print(machine())
    for name in args.names or names:
        print(f"\n=== {name} === ({load_average()} at its start)")
        started = time.perf_counter()
        importlib.import_module(f"benchmarks.bench_{name}").run(quick=args.quick)
        print(f"({name}: {time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
