"""Vision beside the SYNC loop: measurements delivered to the control loop as they come.

`LockstepVision` measures synchronously in step with the control loop (simulation:
deterministic): the pairs a simulated source delivered by the clock's time (`poll(now)`), or
one pair every N control periods from other sources (`read()`, e.g. files:DIR);
`ThreadedVision` runs the camera and the measurement in a thread at the camera's own rate;
`ProcessVision` runs them in a child process, so image processing never holds the GIL the
200 Hz SYNC loop needs (the rig and the bench in real time). All: `poll() -> list of
Measurement`, `publish_extensions(extensions)` (what the legs report, for simulated cameras),
`failures` (frames that gave no pose) with `last_failure`, `close()`.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import queue
import threading
import time
from types import SimpleNamespace

import numpy as np

from host.vision.sources import CameraContext, EndOfFrames, parse_camera_spec
from stewart_common.canbus import (
    VISION_PRIORITY,
    is_realtime,
    ordinary_scheduling,
    prepare_realtime,
)
from stewart_common.errors import JobError, StewartError


class FrozenCamera(JobError):
    """The camera delivered the same pair again: a hung driver or a frozen sensor."""


class FreshFrames:
    """A camera source that refuses a frozen camera: a pair whose images are identical to the
    previous pair's (a real sensor's noise makes that impossible), or whose timestamp did not
    advance, raises FrozenCamera (a failed measurement, counted like any other). Images are
    compared by a digest of every fourth row and column."""

    def __init__(self, source) -> None:
        self.source = source
        self._digest: bytes | None = None
        self._timestamp = -float("inf")

    def read(self):
        return self.check(self.source.read())

    def check(self, frame):
        """`frame`, or FrozenCamera when it repeats the previous one."""
        hasher = hashlib.blake2b(digest_size=16)
        for image in (frame.left, frame.right):
            hasher.update(np.ascontiguousarray(image[::4, ::4]).data)
        digest = hasher.digest()
        repeated, stale = digest == self._digest, not frame.timestamp > self._timestamp
        self._digest, self._timestamp = digest, max(self._timestamp, frame.timestamp)
        if repeated:
            raise FrozenCamera("camera frozen: stereo pair identical to the previous one")
        if stale:
            raise FrozenCamera(f"camera frozen: timestamp {frame.timestamp:.6f} s did not advance")
        return frame

    def close(self) -> None:
        self.source.close()


class LockstepVision:
    """Measure in step with the control loop (one poll per SYNC period): every pair the source
    delivered by `clock()` (sources with `poll(now)`), or the pair `read()` gives every
    `every` polls (other sources)."""

    def __init__(self, source, meter, every: int, clock=None) -> None:
        self.source, self.meter, self.every = FreshFrames(source), meter, max(1, int(every))
        self.clock = clock
        self.polls = 0
        self.failures = 0
        self.last_failure = ""

    def _due(self) -> list:
        """The frames to measure at this poll."""
        if self.clock is not None and hasattr(self.source.source, "poll"):
            return self.source.source.poll(self.clock())
        return [self.source.source.read()] if (self.polls - 1) % self.every == 0 else []

    def poll(self) -> list:
        self.polls += 1
        found: list = []
        try:
            frames = self._due()
        except EndOfFrames:
            raise
        except JobError as exc:
            self._failed(exc)
            return found
        for frame in frames:
            try:
                frame = self.source.check(frame)
                found.append(
                    self.meter.measure(frame.left, frame.right, frame.timestamp, frame.right_timestamp)
                )
            except JobError as exc:
                self._failed(exc)
        return found

    def _failed(self, exc: JobError) -> None:
        self.failures += 1
        self.last_failure = str(exc)

    def publish_extensions(self, extensions) -> None:
        """Lockstep sources read the rig directly."""

    def close(self) -> None:
        self.source.close()


class ThreadedVision:
    """Read and measure continuously in a worker thread (the source's `read()` waits for
    each pair); `poll` returns what is new."""

    def __init__(self, source, meter) -> None:
        self.source, self.meter = FreshFrames(source), meter
        self.failures = 0
        self.last_failure = ""
        self._results: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._work, name="vision", daemon=True)
        with ordinary_scheduling():  # image processing is no real-time work
            self._thread.start()

    def _work(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.source.read()
                self._results.put(
                    self.meter.measure(frame.left, frame.right, frame.timestamp, frame.right_timestamp)
                )
            except EndOfFrames as exc:
                self.failures += 1
                self.last_failure = str(exc)
                return
            except JobError as exc:
                self.failures += 1
                self.last_failure = str(exc)

    def poll(self) -> list:
        found = []
        while True:
            try:
                found.append(self._results.get_nowait())
            except queue.Empty:
                return found

    def publish_extensions(self, extensions) -> None:
        """The source's pose provider reads the rig itself."""

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.source.close()


#: Seconds between the reduced copies of a pair a ProcessVision child sends for a dashboard.
PICTURE_PERIOD = 0.3


class SharedExtensions:
    """The six leg extensions (m) the host publishes for its vision child, without a lock.

    The host runs at real-time priority and the child at a normal one: a lock between them
    lets a child descheduled while holding it stop the host's SYNC loop (priority inversion).
    A sequence number instead, odd while the single writer writes: the reader copies the
    values and takes them only if the number was even and unchanged around the copy."""

    def __init__(self, context) -> None:
        self._cells = context.RawArray("d", 7)  # [sequence, e1 .. e6]

    def publish(self, extensions) -> None:
        """Writer (the host): never waits."""
        cells = self._cells
        values = [float(e) for e in extensions]
        cells[0] += 1.0
        cells[1:7] = values
        cells[0] += 1.0

    def read(self) -> list[float]:
        """Reader (the child): the last complete set, retried while a write is under way."""
        cells = self._cells
        while True:
            sequence = cells[0]
            values = cells[1:7]
            if sequence % 2.0 == 0.0 and cells[0] == sequence:
                return values
            time.sleep(0)


class ProcessVision:
    """Camera and measurement in a child process ('spawn'); the parent only drains results.

    `camera` is a camera spec (host.vision.sources); simulated cameras render the rig at the
    extensions the parent publishes, at `camera_rate` (Hz, None: their own), placed as the
    cameras file `true_cameras_path` says (None: as the host's). With `picture_scale` set the
    child also sends a copy of a pair reduced by that factor every PICTURE_PERIOD s, kept as
    `last` (timestamp, left, right, scale) for a dashboard. A real-time parent's child runs at
    the real-time VISION_PRIORITY once it has started (below the parent's). The child ends when
    the parent does, however it ended (checked at every pair)."""

    def __init__(
        self,
        camera: str,
        geometry_path: str,
        cameras_path: str,
        camera_rate: float | None = None,
        true_cameras_path: str | None = None,
        seed: int = 0,
        picture_scale: float | None = None,
    ) -> None:
        context = multiprocessing.get_context("spawn")
        self.failures = 0
        self.last_failure = ""
        self._pending: list = []
        self.last: SimpleNamespace | None = None  # the newest reduced pair (picture_scale)
        realtime = is_realtime()
        with (
            ordinary_scheduling()
        ):  # the child, and multiprocessing's resource tracker, start at a normal priority
            self._extensions = SharedExtensions(context)
            self._results = context.Queue()
            self._stop = context.Event()
            self._process = context.Process(
                target=_vision_process,
                name="vision",
                daemon=True,
                args=(
                    camera,
                    geometry_path,
                    cameras_path,
                    camera_rate,
                    true_cameras_path,
                    seed,
                    self._extensions,
                    self._results,
                    self._stop,
                    picture_scale,
                    realtime,
                    os.getpid(),
                ),
            )
            self._process.start()

    def wait_for_first_pose(self, manager, camera: str, timeout: float, stop=None) -> None:
        """Keep the bus alive (`manager.idle_until`) until the child has measured a pose;
        JobError naming the camera's problem when it cannot (at once if the child died, e.g.
        a capture device that does not open), returns early on a stop signal."""

        def settled() -> bool:
            return (
                self.ready()
                or not self._process.is_alive()
                or (stop is not None and stop.received is not None)
            )

        manager.idle_until(settled, timeout=timeout)
        if (stop is not None and stop.received is not None) or self.ready():
            return
        why = self.last_failure or "no frames"
        if not self._process.is_alive():
            raise JobError(f"--camera {camera}: the vision process ended ({why}); nothing was moved")
        raise JobError(
            f"--camera {camera}: no pose measured within {timeout:.0f} s ({why}); nothing was moved"
        )

    def publish_extensions(self, extensions) -> None:
        self._extensions.publish(extensions)

    def ready(self) -> bool:
        """True once the child has delivered a pose (kept for the next poll)."""
        self._pending = self.poll()
        return bool(self._pending)

    def poll(self) -> list:
        found, self._pending = self._pending, []
        while True:
            try:
                kind, payload = self._results.get_nowait()
            except queue.Empty:
                return found
            if kind == "pose":
                timestamp, pose, image_points = payload
                found.append(
                    SimpleNamespace(
                        timestamp=timestamp, pose=np.array(pose), image_points=np.array(image_points)
                    )
                )
            elif kind == "picture":
                timestamp, left, right, scale = payload
                self.last = SimpleNamespace(timestamp=timestamp, left=left, right=right, scale=scale)
            else:
                self.failures += 1
                self.last_failure = payload

    def close(self) -> None:
        self._stop.set()
        self._process.join(timeout=2.0)
        if self._process.is_alive():
            self._process.terminate()


def _vision_process(
    camera,
    geometry_path,
    cameras_path,
    camera_rate,
    true_cameras_path,
    seed,
    extensions,
    results,
    stop,
    picture_scale,
    realtime,
    parent,
) -> None:
    """The child: open the source, measure until told to stop or until its parent (pid
    `parent`) is gone (a SIGKILLed host must not leave it holding the cameras at real-time
    priority); results as plain tuples."""
    import signal

    import cv2

    from host.geometry import load_geometry
    from host.vision.cameras import load_cameras
    from host.vision.meter import PoseMeter

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides how to stop

    try:
        geometry, cameras = load_geometry(geometry_path), load_cameras(cameras_path)
        true_cameras = load_cameras(true_cameras_path) if true_cameras_path else None
        context = CameraContext(
            cameras=cameras,
            true_cameras=true_cameras,
            geometry=geometry,
            extensions=extensions.read,
            clock=time.monotonic,
            seed=seed,
            camera_rate=camera_rate,
        )
        source = FreshFrames(parse_camera_spec(camera).open(context))
        meter = PoseMeter(geometry, cameras)
    except StewartError as exc:  # bad files or a camera that does not open: one line to the parent
        results.put(("failure", str(exc)))
        return
    if realtime:
        prepare_realtime(VISION_PRIORITY)
    next_picture = 0.0
    try:
        while not stop.is_set() and os.getppid() == parent:
            try:
                frame = source.read()
                if picture_scale is not None and time.monotonic() >= next_picture:
                    next_picture = time.monotonic() + PICTURE_PERIOD
                    left, right = (
                        cv2.resize(
                            image, None, fx=picture_scale, fy=picture_scale, interpolation=cv2.INTER_AREA
                        )
                        for image in (frame.left, frame.right)
                    )
                    results.put(("picture", (frame.timestamp, left, right, picture_scale)))
                measurement = meter.measure(frame.left, frame.right, frame.timestamp, frame.right_timestamp)
                results.put(
                    (
                        "pose",
                        (measurement.timestamp, measurement.pose.tolist(), measurement.image_points.tolist()),
                    )
                )
            except EndOfFrames as exc:
                results.put(("failure", str(exc)))
                return
            except JobError as exc:
                results.put(("failure", str(exc)))
    finally:
        source.close()
