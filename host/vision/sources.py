"""Where stereo frames come from, behind one interface: `read() -> StereoFrame`, `close()`.

- `opencv:I,J`: two capture devices; both are grabbed, then both retrieved, so the pair is as
  simultaneous as the USB bus allows; timestamp = the clock between the two grabs.
- `files:DIR`: a recorded session (`FrameRecorder` writes it): `DIR/frames.csv` with
  `index,timestamp` and `DIR/NNNNNN_left.png`, `DIR/NNNNNN_right.png`; without frames.csv,
  every `*_left.png` with its `*_right.png`, in name order, at timestamps 0, 1, 2, ... s.
- `sim:T` (or `SimulatedCameras` directly): rendered images of a platform of true geometry T
  at the pose a provider returns (the closed loop gives the true pose).

Timestamps are seconds (time.monotonic for live cameras). Images are uint8 grey.
"""

from __future__ import annotations

import csv
import io
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

import cv2
import numpy as np

from common.errors import InputError, JobError
from host.vision.markers import to_grey

PoseProvider = Callable[[], tuple[np.ndarray, float]]


@dataclass(frozen=True)
class StereoFrame:
    """One stereo pair: timestamp (s), left and right uint8 grey images."""

    timestamp: float
    left: np.ndarray
    right: np.ndarray


class EndOfFrames(JobError):
    """A recorded session has no more frames."""


class CameraSource(Protocol):
    """What the pipeline reads frames from."""

    def read(self) -> StereoFrame: ...

    def close(self) -> None: ...


class _Closing:
    """Context-manager support for the sources."""

    def close(self) -> None:
        """Release the source (idempotent)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _quiet_capture(index: int) -> cv2.VideoCapture:
    """cv2.VideoCapture(index) without OpenCV's own warnings on stderr (we report one line)."""
    logging = cv2.utils.logging
    previous = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    try:
        return cv2.VideoCapture(index)
    finally:
        logging.setLogLevel(previous)


class OpenCVCameras(_Closing):
    """Two cv2.VideoCapture devices read as a pair (grab both, then retrieve both).
    `open_capture(index)` makes a capture (tests pass a fake)."""

    def __init__(self, left: int, right: int, clock: Callable[[], float] = time.monotonic,
                 open_capture: Callable[[int], object] | None = None):
        self._clock = clock
        self._captures = []
        for index in (left, right):
            capture = (open_capture or _quiet_capture)(index)
            if not capture.isOpened():
                self.close()
                raise JobError(f"opencv:{left},{right}: cannot open capture device {index}")
            self._captures.append(capture)
        self._indices = (left, right)

    def read(self) -> StereoFrame:
        before = self._clock()
        for index, capture in zip(self._indices, self._captures):
            if not capture.grab():
                raise JobError(f"opencv camera {index}: cannot grab a frame")
        timestamp = 0.5 * (before + self._clock())
        images = []
        for index, capture in zip(self._indices, self._captures):
            ok, image = capture.retrieve()
            if not ok or image is None:
                raise JobError(f"opencv camera {index}: cannot retrieve the grabbed frame")
            images.append(to_grey(image))
        return StereoFrame(timestamp, images[0], images[1])

    def close(self) -> None:
        for capture in self._captures:
            capture.release()
        self._captures = []


def frame_name(index: int, side: str) -> str:
    """File name of one image of a recorded pair."""
    return f"{index:06d}_{side}.png"


class FileCameras(_Closing):
    """Replays a recorded session (see the module docstring for the layout)."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise InputError(f"files:{directory}: not a directory")
        self._entries = self._index()
        if not self._entries:
            raise InputError(f"files:{directory}: no stereo pairs (*_left.png with *_right.png) found")
        self._next = 0

    def _index(self) -> list[tuple[float, Path, Path]]:
        listing = self.directory / "frames.csv"
        if not listing.exists():
            lefts = sorted(self.directory.glob("*_left.png"))
            pairs = [(left, left.with_name(left.name[: -len("_left.png")] + "_right.png")) for left in lefts]
            return [(float(i), left, right) for i, (left, right) in enumerate(pairs) if right.exists()]
        entries = []
        text = listing.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]  # a recording cut short: drop its partial last line
        for line, row in enumerate(csv.DictReader(io.StringIO(text)), start=2):
            try:
                index, timestamp = int(row["index"]), float(row["timestamp"])
            except (KeyError, TypeError, ValueError):
                raise InputError(f"{listing}: line {line}: expected columns index,timestamp") from None
            entries.append((timestamp, self.directory / frame_name(index, "left"), self.directory / frame_name(index, "right")))
        return entries

    def __len__(self) -> int:
        return len(self._entries)

    def read(self) -> StereoFrame:
        if self._next >= len(self._entries):
            raise EndOfFrames(f"files:{self.directory}: no more frames after {len(self._entries)} pairs")
        timestamp, left, right = self._entries[self._next]
        self._next += 1
        for path in (left, right):
            if not path.is_file():
                raise JobError(f"files:{self.directory}: frame {self._next - 1}: {path.name} is missing")
        return StereoFrame(timestamp, read_image(left), read_image(right))


def read_image(path: str | os.PathLike) -> np.ndarray:
    """A grey uint8 image from a file: InputError if missing, JobError if unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: image file not found")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise JobError(f"{path}: unreadable image (not a format OpenCV can decode)")
    return image


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an image atomically (PNG by the suffix of `path`)."""
    path = Path(path)
    ok, data = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise JobError(f"{path}: cannot encode the image")
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data.tobytes())
    os.replace(tmp, path)


class FrameRecorder(_Closing):
    """Writes stereo pairs as a session FileCameras replays. Each pair's images are written
    atomically before its line is appended to frames.csv (and flushed), so a crash leaves a
    readable session: at worst a partial last line, which the replay ignores."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._count = 0
        self._listing = (self.directory / "frames.csv").open("w", encoding="utf-8")
        self._listing.write("index,timestamp\n")
        self._listing.flush()

    def write(self, frame: StereoFrame) -> None:
        index = self._count
        write_image(self.directory / frame_name(index, "left"), frame.left)
        write_image(self.directory / frame_name(index, "right"), frame.right)
        self._listing.write(f"{index},{frame.timestamp!r}\n")
        self._listing.flush()
        self._count += 1

    def close(self) -> None:
        if not self._listing.closed:
            self._listing.close()


class SimulatedCameras(_Closing):
    """Renders the pose `pose_provider()` returns as (pose relative to home, timestamp s)."""

    def __init__(self, renderer, pose_provider: PoseProvider):
        self.renderer = renderer
        self._provider = pose_provider

    def read(self) -> StereoFrame:
        pose, timestamp = self._provider()
        left, right = self.renderer.render(pose)
        return StereoFrame(float(timestamp), left, right)


def parse_camera_spec(spec: str) -> tuple[str, str]:
    """(kind, argument) of `opencv:I,J`, `files:DIR` or `sim:T`; InputError for a bad spec,
    so a command can refuse it before it opens a bus or starts a vision process."""
    kind, _, argument = spec.partition(":")
    if kind == "opencv":
        parts = argument.split(",")
        if len(parts) != 2 or not all(part.strip().isdigit() for part in parts):
            raise InputError(f"--camera {spec}: expected opencv:I,J with two device numbers")
    elif kind == "files":
        if not argument:
            raise InputError(f"--camera {spec}: expected files:DIR")
    elif kind == "sim":
        if not argument:
            raise InputError(f"--camera {spec}: expected sim:T with T a true-geometry file")
    else:
        raise InputError(f"--camera {spec}: expected opencv:I,J, files:DIR or sim:T")
    return kind, argument


def open_camera_source(spec: str, *, cameras=None, pose_provider: PoseProvider | None = None,
                       render_options=None, seed: int = 0) -> CameraSource:
    """`opencv:I,J`, `files:DIR` or `sim:T` (T a true-geometry file; needs `cameras`, a
    StereoCameras, and `pose_provider`). InputError for a bad spec."""
    kind, argument = parse_camera_spec(spec)
    if kind == "opencv":
        left, right = (int(part) for part in argument.split(","))
        return OpenCVCameras(left, right)
    if kind == "files":
        return FileCameras(argument)
    from host.geometry import load_geometry
    from host.sim.render import RenderOptions, StereoRenderer

    if cameras is None or pose_provider is None:
        raise InputError(f"--camera {spec}: simulated cameras need a cameras file and the simulated rig's pose")
    renderer = StereoRenderer(load_geometry(argument), cameras, seed, render_options or RenderOptions())
    return SimulatedCameras(renderer, pose_provider)
