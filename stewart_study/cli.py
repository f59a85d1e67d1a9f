"""`stewart-study SPEC.yaml --out DIR`: a tolerance or design study (docs/study.md). Every
sample of SPEC runs on local worker processes or an existing Dask cluster; one row per
sample in DIR/results.csv as it finishes; the summary (percentiles, sensitivity) in
DIR/summary.json and plots beside it. Ctrl-C (or SIGTERM) stops, keeping every finished sample; --resume
runs only the samples not yet in the file. Exit 0 done, 1 the job failed, 2 bad input, 130
interrupted."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys

from stewart_common.cli import add_traceback_option, add_version_option, print_json, report_error
from stewart_common.errors import StewartError
from stewart_common.files import atomic_write_text, check_output_folder

PROG = "stewart-study"
MAX_WORKERS = 256


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"expected a whole number in [1, {MAX_WORKERS}], got {text!r}")
    return value


def _samples(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Run a tolerance or design study of the simulated rig: every sample of SPEC (its world, "
        "the parameters varied and their distributions) is one closed-loop experiment, one row of DIR/results.csv "
        "(errors in m and rad); the summary (p50, p95, worst, sensitivity) in DIR/summary.json.",
    )
    add_version_option(parser)
    add_traceback_option(parser)
    parser.add_argument("spec", metavar="SPEC.yaml", help="the study file (docs/study.md)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the study's folder (made if missing)")
    parser.add_argument(
        "--samples", type=_samples, metavar="N", help="the number of samples (default: SPEC's)"
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="the paper's trajectory in S seconds (default: SPEC's)"
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=_workers, metavar="N", help="local worker processes (default: the machine's cores)"
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at tcp://HOST:PORT (pip install '.[study]')",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue DIR's study: run only the samples not in results.csv"
    )
    parser.add_argument(
        "--json", action="store_true", help="print the summary as one JSON object (m, rad; as summary.json)"
    )
    return parser


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    previous = signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops the study as Ctrl-C does
    try:
        return run(args)
    except StewartError as exc:
        return report_error(PROG, exc, args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(args) -> int:
    import json

    from stewart_study.executors import DaskCluster, LocalWorkers
    from stewart_study.progress import Progress
    from stewart_study.results import RESULTS, ResultsFile, read_rows
    from stewart_study.sample import load_setup, run_sample
    from stewart_study.spec import PARAMETERS, load_spec
    from stewart_study.summary import plot_study, summarize

    spec = load_spec(args.spec).with_overrides(args.samples, args.duration)
    setup = load_setup(spec)
    out = check_output_folder(args.out, "--out")
    executor = DaskCluster(args.scheduler) if args.scheduler else LocalWorkers(args.workers)
    interrupted = False
    with executor, ResultsFile(out, setup.columns(), spec.to_json(), args.resume) as results:
        todo = [k for k in range(spec.samples) if k not in results.done]
        print(
            f"{PROG}: {len(todo)} of {spec.samples} samples to run on {executor.name}, results in {results.path}",
            file=sys.stderr,
        )
        progress = Progress(sys.stderr, spec.samples, len(results.done))
        try:
            with contextlib.closing(executor.results(run_sample, setup, todo)) as finished:
                for row in finished:  # closed on Ctrl-C wherever it strikes: the samples in flight end
                    results.append(row)
                    progress.update(len(results.done))
        except KeyboardInterrupt:
            interrupted = True
        finally:
            progress.finish()
    _, rows = read_rows(out / RESULTS)
    varied = {name: PARAMETERS[name].categorical for name in spec.varied}
    summary = {
        "spec": spec.source,
        "world": spec.world,
        "duration_s": spec.duration,
        **summarize(rows, varied),
    }
    summary["plots"] = [path.name for path in plot_study(rows, varied, out)]
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, allow_nan=False) + "\n")
    if interrupted:
        print(
            f"{PROG}: interrupted: {len(rows)} of {spec.samples} samples in {out / RESULTS} "
            "(--resume runs the others)",
            file=sys.stderr,
        )
        return 130
    if args.json:
        print_json(summary)
    else:
        print(report(summary))
    return 0


def report(summary: dict) -> str:
    """The summary for people: the closed loop's percentiles (mm, mrad) and what explains its
    3D error."""
    from stewart_study.summary import ERRORS, ranking

    lines = [
        f"{summary['completed']} samples completed, {summary['failed']} failed "
        f"({summary['world']}, the paper's trajectory in {summary['duration_s']:g} s)"
    ]
    if summary.get("limited"):
        lines.append(
            f"{summary['limited']} of them had their vision correction limited (a rig beyond the tolerance "
            "its geometry states: stewart-calib geometry or bundle, or --max-correction; docs/correction.md)"
        )
    if summary["percentiles"]:
        lines.append(f"{'error':<12}{'p50':>10}{'p95':>10}{'worst':>10}")
        for name in ERRORS:
            unit = "mrad" if name[-5:] in ("alpha", "_beta", "theta") else "mm"
            cell = summary["percentiles"][name]
            lines.append(
                f"{name:<12}"
                + "".join(f"{cell[key] * 1e3:>10.4f}" for key in ("p50", "p95", "worst"))
                + f"  {unit}"
            )
        explained = ranking(summary)
        if explained:
            lines.append(
                "closed_3d is explained by (first-order index, standardized regression coefficient):"
            )
            for name, index, src in explained:
                lines.append(f"  {name:<20}{index:>8.3f}{'' if src is None else f'{src:>+9.3f}'}")
    return "\n".join(lines)
