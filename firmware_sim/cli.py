"""`firmware_sim`: simulated link controllers on a CAN bus, until SIGINT/SIGTERM.

    firmware_sim --can vcan0 [--interface socketcan] [--nodes 1-6] [--lockstep] [--config F] [--engine c]
    firmware_sim --interface remote --can ws://127.0.0.1:PORT/ --nodes 1,2

`--can` and `--interface` go straight to python-can; without them python-can's own config
file and CAN_INTERFACE / CAN_CHANNEL variables decide. Logs state changes and faults on
stderr. Exit status: 0 after a signal, 1 the bus could not be opened, 2 bad usage or input
(one line, e.g. `firmware_sim: error: --nodes: node 7 outside 1..6`).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading

from firmware_sim.config import default_config, load_firmware_config
from firmware_sim.record import StepRecorder
from firmware_sim.runtime import ENGINES, FirmwareRuntime
from protocol.frames import NODE_IDS
from stewart_common.canbus import close_bus, open_bus, prepare_realtime
from stewart_common.cli import add_traceback_option, add_version_option, report_error, seed
from stewart_common.errors import InputError, JobError, StewartError

PROG = "firmware_sim"


def parse_nodes(text: str) -> tuple[int, ...]:
    """`1-6`, `1,3,5`, `2-4,6` -> sorted node ids; InputError naming --nodes otherwise (an id
    given twice too: two nodes with one id would answer each other's frames)."""
    ids: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        low, dash, high = part.partition("-")
        try:
            first = int(low)
            last = int(high) if dash else first
        except ValueError:
            raise InputError(f"--nodes: {text!r}: expected ids like 1-6 or 1,3,5") from None
        if first > last:
            raise InputError(f"--nodes: {part!r}: range runs backwards")
        for node in range(first, last + 1):
            if node not in NODE_IDS:
                raise InputError(f"--nodes: node {node} outside {NODE_IDS[0]}..{NODE_IDS[-1]}")
            if node in ids:
                raise InputError(f"--nodes: node {node} given twice")
            ids.add(node)
    return tuple(sorted(ids))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Simulated link microcontrollers of the Stewart "
        "platform on a CAN bus (python-can), until SIGINT or SIGTERM.",
    )
    add_version_option(parser)
    add_traceback_option(parser)
    parser.add_argument(
        "--can", metavar="CHANNEL", help="python-can channel, e.g. vcan0 or ws://127.0.0.1:PORT/"
    )
    parser.add_argument(
        "--interface", metavar="NAME", help="python-can interface, e.g. socketcan, remote, virtual"
    )
    parser.add_argument("--nodes", default="1-6", help="node ids to host, e.g. 1-6 or 1,3,5 (default 1-6)")
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="advance simulated time only with the host's SYNC (default: wall clock, 1 kHz)",
    )
    parser.add_argument("--config", metavar="FILE", help="YAML overriding firmware_sim/defaults.yaml")
    parser.add_argument(
        "--engine",
        choices=ENGINES,
        default="python",
        help="what runs the nodes' logic: python (the reference, default) or c (the C firmware, "
        "built with `make -C firmware`; found in $STEWART_LINK_LIBRARY or the source tree's firmware/build)",
    )
    parser.add_argument("--seed", type=seed, default=0, help="seed of encoder noise and fault injection")
    parser.add_argument("--quiet", action="store_true", help="log faults only, not state changes")
    parser.add_argument(
        "--record",
        metavar="FILE.npz",
        help="record every node's every control step (clock, bus "
        "time, state, setpoint, true extension, buffer lead) and write it on exit",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    """Open the bus, host the nodes until a signal, shut down cleanly."""
    nodes = parse_nodes(args.nodes)
    config = load_firmware_config(args.config) if args.config else default_config()
    logging.basicConfig(
        format="%(asctime)s %(message)s",
        level=logging.WARNING if args.quiet else logging.INFO,
        stream=sys.stderr,
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    bus = open_bus(args.can, args.interface)
    if not args.lockstep and not prepare_realtime():
        logging.getLogger("firmware_sim").info(
            "firmware_sim: no real-time scheduling (not permitted); a loaded machine may delay the 1 kHz loop"
        )
    try:
        recorder = StepRecorder(nodes) if args.record else None
        runtime = FirmwareRuntime(
            bus,
            node_ids=nodes,
            clock="lockstep" if args.lockstep else "realtime",
            config=config,
            seed=args.seed,
            recorder=recorder,
            engine=args.engine,
        )
        try:
            with runtime:
                while not stop.wait(0.2):
                    if runtime.bus_failed.is_set():
                        raise JobError(f"CAN bus lost: {args.can or 'default channel'}")
            logging.getLogger("firmware_sim").info("firmware_sim: stopped by signal")
        finally:
            if recorder is not None:
                recorder.save(args.record)
    finally:
        close_bus(bus)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except StewartError as exc:
        return report_error(PROG, exc, args)
    except KeyboardInterrupt:
        return 0
