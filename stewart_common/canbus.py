"""Opening a CAN bus for the host and for firmware_sim, the same way: python-can's own
interfaces and configuration, remote buses on this machine only, one-line errors; and the
process set-up of real-time command-line runs."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from typing import Any
from urllib.parse import urlparse

import can

from stewart_common.errors import InputError, JobError

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
REALTIME_SWITCH_INTERVAL = 0.001  # s, sys.setswitchinterval for real-time runs
REALTIME_PRIORITY = 10  # SCHED_FIFO priority (1..99) of real-time runs, where allowed
#: The real-time host's vision process: below the SYNC loop and the nodes (and a bench's relay,
#: which stands in for the bus), above every ordinary job, so a busy machine does not starve
#: the measurements the closed loop needs.
VISION_PRIORITY = 4
#: stewart-relay, the bench's python-can-remote bus: it stands in for a CAN bus, which a busy CPU
#: cannot hold up, so above every ordinary job; below the host's and firmware_sim's own
#: REALTIME_PRIORITY, or it would take their CPU (SCHED_FIFO threads of one priority do not
#: preempt each other).
RELAY_PRIORITY = 5


def open_bus(channel: str | None, interface: str | None, **options: Any) -> can.BusABC:
    """A python-can bus for the host and for firmware_sim. None for channel/interface defers
    to python-can's config file and CAN_INTERFACE/CAN_CHANNEL; with a channel but no interface
    configured anywhere, SocketCAN on Linux (`--can can0` just works). A remote bus must be on
    this machine. JobError with python-can's reason (one line) when it cannot be opened."""
    if interface == "remote" and channel is not None:
        host = urlparse(channel).hostname
        if host not in LOOPBACK_HOSTS:
            raise InputError(f"--can: {channel}: remote buses are allowed on 127.0.0.1/localhost only")
    if (
        interface is None
        and channel is not None
        and sys.platform.startswith("linux")
        and not _interface_configured()
    ):
        interface = "socketcan"
    try:
        return can.Bus(channel=channel, interface=interface, **options)  # None: python-can's config
    except Exception as exc:  # python-can raises many types (CanError, OSError, ValueError, ImportError)
        where = f"{interface or 'default interface'}:{channel or 'default channel'}"
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        hint = ""
        if interface == "socketcan" and "No such device" in reason:
            hint = f" (a bench without hardware: sudo ip link add dev {channel} type vcan && sudo ip link set up {channel})"
        elif interface == "socketcan" and "Address family not supported" in reason:
            hint = " (this kernel has no SocketCAN: use the python-can-remote bench, --interface remote --can ws://127.0.0.1:PORT/)"
        elif channel is None and interface is None:
            hint = " (give --interface and --can, or set CAN_INTERFACE and CAN_CHANNEL)"
        raise JobError(f"cannot open CAN bus {where}: {reason}{hint}") from None


def _interface_configured() -> bool:
    """Does python-can's config file or CAN_INTERFACE name an interface?"""
    try:
        return bool(can.util.load_config().get("interface"))
    except can.CanInterfaceNotImplementedError:  # what load_config raises when none is named
        return False


def prepare_realtime(priority: int = REALTIME_PRIORITY) -> bool:
    """Make this process fit for a 1 ms / 5 ms real-time loop (called by the command-line
    tools, not by the library, so tests and embedding programs keep their scheduling): a 1 ms
    GIL switch interval (a thread waiting for the GIL waits up to it: 5 ms by default, a whole
    SYNC period), and the SCHED_FIFO real-time class at `priority` where the system allows it
    (root, or CAP_SYS_NICE / rtprio in limits.conf) for every thread of the process, those
    it starts later included: a thread at a normal priority that holds the GIL (python-can's
    receive thread, a log writer) would make the real-time one wait for whatever else the
    machine runs. Child processes are started at a normal priority (`ordinary_scheduling`)
    and choose their own.
    Returns whether real-time scheduling is on."""
    sys.setswitchinterval(REALTIME_SWITCH_INTERVAL)
    policy = getattr(os, "SCHED_FIFO", None)
    if policy is None:
        return False
    try:
        for thread in _threads():
            os.sched_setscheduler(thread, policy, os.sched_param(priority))
    except (PermissionError, OSError):
        return False
    return True


def is_realtime() -> bool:
    """Does the calling thread run in the SCHED_FIFO real-time class?"""
    return hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) == os.SCHED_FIFO


def _threads() -> list[int]:
    """This process's thread ids (Linux), or [0]: the calling thread."""
    try:
        return [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


@contextlib.contextmanager
def ordinary_scheduling():
    """Run the block with the calling thread at the normal scheduling class, then restore it:
    a child process started inside (the vision process, the web process) does not inherit the
    real-time class, so its image processing never takes the CPU from the SYNC loop."""
    if not is_realtime():
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        yield
    finally:
        with contextlib.suppress(PermissionError, OSError):
            os.sched_setscheduler(0, policy, param)


def close_bus(bus: can.BusABC) -> None:
    """Shut the bus down; a bus that is already gone (e.g. the remote server died) is only logged."""
    try:
        bus.shutdown()
    except Exception as exc:  # the back-end's own socket errors
        logging.getLogger(__name__).warning("firmware_sim: bus shutdown: %s", exc)
        can.BusABC.shutdown(bus)  # mark it shut, so its finaliser does not try again
