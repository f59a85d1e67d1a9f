"""Real-time scheduling of the command-line runs (stewart_common.canbus): every thread of a real-time
process is in the real-time class, those started before and after prepare_realtime (python-can's
receive thread holds the GIL the SYNC loop needs), child processes are not, and the vision
child's extensions are shared without a lock (host.vision.feed.SharedExtensions)."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
import time

import pytest

from host.vision.feed import SharedExtensions

PROBE = """
import json, os, subprocess, sys, threading
from stewart_common.canbus import VISION_PRIORITY, ordinary_scheduling, prepare_realtime
release = threading.Event()
early = threading.Thread(target=release.wait)
early.start()
if not prepare_realtime():
    release.set()
    print(json.dumps(None))
    sys.exit(0)
late = []
thread = threading.Thread(target=lambda: late.append(os.sched_getscheduler(0)))
thread.start(); thread.join()
with ordinary_scheduling():
    child = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                           capture_output=True, text=True, check=True).stdout
print(json.dumps({"early": os.sched_getscheduler(early.native_id), "late": late[0], "child": int(child),
                  "main_after": os.sched_getscheduler(0)}))
release.set()
"""


@pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="no SCHED_FIFO on this system")
def test_every_thread_is_real_time_and_children_are_not():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, check=True, timeout=60, env=env
    ).stdout
    policies = json.loads(out)
    if policies is None:
        pytest.skip("real-time scheduling not permitted here")
    assert policies == {
        "early": os.SCHED_FIFO,
        "late": os.SCHED_FIFO,
        "child": os.SCHED_OTHER,
        "main_after": os.SCHED_FIFO,
    }


def _count_torn(shared, reads, done, result) -> None:
    """The vision child's side: read until told to stop, counting the reads in `reads`; how
    many of them mixed two publishes."""
    torn = 0
    while not done.is_set():
        values = shared.read()
        reads.value += 1
        torn += len(set(values)) != 1  # every publish writes six equal values
    result.put(torn)


@pytest.mark.skipif(sys.platform != "linux", reason="fork start method")
@pytest.mark.slow
def test_shared_extensions_are_read_whole_while_written_from_another_process():
    context = multiprocessing.get_context("fork")
    shared = SharedExtensions(context)
    assert shared.read() == [0.0] * 6
    reads, done, result = context.RawValue("q", 0), context.Event(), context.Queue()
    reader = context.Process(target=_count_torn, args=(shared, reads, done, result))
    reader.start()
    published, deadline = 0, time.monotonic() + 30.0
    while reads.value < 20_000 and time.monotonic() < deadline:  # write while the reader reads
        published += 1
        shared.publish([float(published)] * 6)
    done.set()
    torn = result.get(timeout=30)
    reader.join(timeout=30)
    assert reads.value >= 20_000 and torn == 0
    assert shared.read() == [float(published)] * 6
