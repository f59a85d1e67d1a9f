"""`stewart-relay`: the bench's CAN bus without vcan, a python-can-remote server on 127.0.0.1.

    stewart-relay [--port 54701]

Clients join with `--interface remote --can ws://127.0.0.1:PORT/` (firmware_sim, stewart-host,
python-can's own tools); every frame one client sends reaches all the others, as on a CAN bus.
It is python-can-remote's server (`python -m can_remote -i virtual -c 0 -H 127.0.0.1 -p PORT`)
with two differences that matter on a bench: it listens on the loopback interface only (the
server's own default is every interface), and it runs at SCHED_FIFO RELAY_PRIORITY where the
system allows it (root, or rtprio in limits.conf), like firmware_sim and stewart-host: a relay
at a normal priority is the chain's weak link on a busy machine (frames sit in it while a CPU
burner runs, and the nodes' setpoint buffers run dry). Until SIGINT/SIGTERM; exit 0 then, 1 if
the port cannot be bound, 2 bad usage.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading

from can_remote import DEFAULT_PORT
from can_remote.server import RemoteServer

from stewart_common.canbus import RELAY_PRIORITY, prepare_realtime
from stewart_common.cli import add_version_option

PROG = "stewart-relay"


def start_relay(port: int) -> RemoteServer:
    """A python-can-remote server on 127.0.0.1:`port` (0: any free port, see `server_port`)
    over python-can's `virtual` interface, accepting connections in a daemon thread. Each
    client's threads start from that thread, so they share its scheduling. OSError if the
    port is taken."""
    server_log = logging.getLogger("can_remote.server")
    level = server_log.level
    server_log.setLevel(logging.WARNING)  # its start-up lines name port 0 and a web page
    try:
        server = RemoteServer("127.0.0.1", port, interface="virtual", channel="stewart-relay")
    finally:
        server_log.setLevel(level)
    threading.Thread(target=server.serve_forever, name="stewart-relay", daemon=True).start()
    return server


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="A CAN bus for a bench without vcan: a python-can-remote server on 127.0.0.1 only, "
        f"at real-time priority (SCHED_FIFO {RELAY_PRIORITY}) where the system allows it. Clients use "
        "--interface remote --can ws://127.0.0.1:PORT/. Runs until Ctrl-C.",
    )
    add_version_option(parser)
    parser.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"TCP port on 127.0.0.1 (default {DEFAULT_PORT}; 0 picks a free one)",
    )
    parser.add_argument(
        "--quiet", action="store_true", help="log errors only, not clients joining and leaving"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 0 <= args.port <= 65535:
        print(f"{PROG}: error: --port: {args.port} outside 0..65535", file=sys.stderr)
        return 2
    logging.basicConfig(
        format="%(asctime)s %(message)s",
        stream=sys.stderr,
        level=logging.WARNING if args.quiet else logging.INFO,
    )
    logging.getLogger("can").setLevel(logging.WARNING)  # python-can's per-bus chatter
    realtime = prepare_realtime(RELAY_PRIORITY)  # before any thread starts: they inherit it
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        server = start_relay(args.port)
    except OSError as exc:
        print(
            f"{PROG}: error: cannot listen on 127.0.0.1:{args.port}: {exc.strerror or exc}", file=sys.stderr
        )
        return 1
    scheduling = f"SCHED_FIFO {RELAY_PRIORITY}" if realtime else "normal priority: real time not permitted"
    print(
        f"{PROG}: serving ws://127.0.0.1:{server.server_port}/ ({scheduling}); Ctrl-C stops it",
        file=sys.stderr,
        flush=True,
    )
    stop.wait()
    server.shutdown()
    server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
