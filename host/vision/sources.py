"""Where stereo frames come from, behind one interface: `read() -> StereoFrame`, `close()`.

- `opencv:I,J`: two capture devices; both are grabbed, then both retrieved, so the pair is as
  simultaneous as the USB bus allows; timestamp = the clock between the two grabs.
- `files:DIR`: a recorded session (`FrameRecorder` writes it): `DIR/frames.csv` with
  `index,timestamp[,right_timestamp]` (the right image's own exposure instant, when the camera
  gave one) and `DIR/NNNNNN_left.png`, `DIR/NNNNNN_right.png`; without frames.csv,
  every `*_left.png` with its `*_right.png`, in name order, at timestamps 0, 1, 2, ... s.
- `sim:T`: rendered images of a simulated rig of true geometry T, or `sim:WORLD` of a simulated
  world (a preset name or world file: true geometry, true cameras and how they behave), by
  host.sim.cameras. Simulated sources also have `poll(now) -> list[StereoFrame]`: the pairs
  delivered by clock time `now` (s), which lockstep vision uses instead of `read()`.

The kinds live in one table, `CAMERA_KINDS` (python-can's interface table is the model): a
new kind is one entry naming the function that opens it. Timestamps are seconds
(time.monotonic for live cameras). Images are uint8 grey.
"""

from __future__ import annotations

import csv
import importlib
import io
import os
import struct
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import cv2
import numpy as np

from host.vision.markers import to_grey
from stewart_common.errors import InputError, JobError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

if TYPE_CHECKING:
    from host.geometry import Geometry
    from host.vision.cameras import StereoCameras


@dataclass(frozen=True)
class StereoFrame:
    """One stereo pair: timestamp (s, the left exposure), left and right uint8 grey images, and
    the right image's own exposure instant (s) when the source knows it (None: the same)."""

    timestamp: float
    left: np.ndarray
    right: np.ndarray
    right_timestamp: float | None = None


class EndOfFrames(JobError):
    """A recorded session has no more frames."""


class CameraSource(Protocol):
    """What the pipeline reads frames from."""

    def read(self) -> StereoFrame: ...

    def close(self) -> None: ...


class ClosingSource:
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


class OpenCVCameras(ClosingSource):
    """Two cv2.VideoCapture devices read as a pair (grab both, then retrieve both).
    `open_capture(index)` makes a capture (tests pass a fake)."""

    def __init__(
        self,
        left: int,
        right: int,
        clock: Callable[[], float] = time.monotonic,
        open_capture: Callable[[int], cv2.VideoCapture] | None = None,
    ):
        self._clock = clock
        self._captures: list[cv2.VideoCapture] = []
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


class FileCameras(ClosingSource):
    """Replays a recorded session (see the module docstring for the layout)."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise InputError(f"files:{directory}: not a directory")
        self._entries = self._index()
        if not self._entries:
            raise InputError(f"files:{directory}: no stereo pairs (*_left.png with *_right.png) found")
        self._next = 0

    def _index(self) -> list[tuple[float, float | None, Path, Path]]:
        listing = self.directory / "frames.csv"
        if not listing.exists():
            lefts = sorted(self.directory.glob("*_left.png"))
            pairs = [(left, left.with_name(left.name[: -len("_left.png")] + "_right.png")) for left in lefts]
            return [(float(i), None, left, right) for i, (left, right) in enumerate(pairs) if right.exists()]
        entries = []
        text = listing.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]  # a recording cut short: drop its partial last line
        for line, row in enumerate(csv.DictReader(io.StringIO(text)), start=2):
            try:
                index, timestamp = int(row["index"]), float(row["timestamp"])
                right_timestamp = float(row["right_timestamp"]) if row.get("right_timestamp") else None
            except (KeyError, TypeError, ValueError):
                raise InputError(
                    f"{listing}: line {line}: expected columns index,timestamp[,right_timestamp]"
                ) from None
            entries.append(
                (
                    timestamp,
                    right_timestamp,
                    self.directory / frame_name(index, "left"),
                    self.directory / frame_name(index, "right"),
                )
            )
        return entries

    def __len__(self) -> int:
        return len(self._entries)

    def read(self) -> StereoFrame:
        if self._next >= len(self._entries):
            raise EndOfFrames(f"files:{self.directory}: no more frames after {len(self._entries)} pairs")
        timestamp, right_timestamp, left, right = self._entries[self._next]
        self._next += 1
        for path in (left, right):
            if not path.is_file():
                raise JobError(f"files:{self.directory}: frame {self._next - 1}: {path.name} is missing")
        return StereoFrame(timestamp, read_image(left), read_image(right), right_timestamp)


def read_image(path: str | os.PathLike) -> np.ndarray:
    """A grey uint8 image from a file: InputError if missing, JobError if unreadable."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: a directory, not an image file")
    if not path.is_file():
        raise InputError(f"{path}: image file not found")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise JobError(f"{path}: unreadable image (not a format OpenCV can decode)")
    return image


def write_image(path: str | os.PathLike, image: np.ndarray, *, pixels_per_metre: int | None = None) -> None:
    """Write an image atomically (PNG by the suffix of `path`); `pixels_per_metre`, for a PNG,
    records the resolution it prints at (which cv2.imencode cannot)."""
    path = Path(path)
    ok, encoded = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise JobError(f"{path}: cannot encode the image")
    data = encoded.tobytes()
    if pixels_per_metre is not None:
        data = png_with_resolution(data, pixels_per_metre)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def png_with_resolution(png: bytes, pixels_per_metre: int) -> bytes:
    """`png` with a pHYs chunk (the physical pixel size, the same both ways) after its IHDR
    chunk, replacing any it had: what image viewers print "at 100 %" by."""
    if png[:8] != PNG_SIGNATURE or png[12:16] != b"IHDR":
        raise ValueError("not a PNG")
    if not 0 < pixels_per_metre < 2**31:
        raise ValueError(f"pixels per metre must be in 1..2**31-1, got {pixels_per_metre}")
    header_end = 8 + 12 + struct.unpack(">I", png[8:12])[0]
    body = struct.pack(">IIB", pixels_per_metre, pixels_per_metre, 1)  # unit 1: the metre
    chunk = struct.pack(">I", len(body)) + b"pHYs" + body + struct.pack(">I", zlib.crc32(b"pHYs" + body))
    rest, position = [], header_end
    while position < len(png):
        length = struct.unpack(">I", png[position : position + 4])[0]
        end = position + 12 + length
        if png[position + 4 : position + 8] != b"pHYs":
            rest.append(png[position:end])
        position = end
    return png[:header_end] + chunk + b"".join(rest)


class FrameRecorder(ClosingSource):
    """Writes stereo pairs as a session FileCameras replays. Each pair's images are written
    atomically before its line is appended to frames.csv (and flushed), so a crash leaves a
    readable session: at worst a partial last line, which the replay ignores."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._count = 0
        self._listing = (self.directory / "frames.csv").open("w", encoding="utf-8")
        self._listing.write("index,timestamp,right_timestamp\n")
        self._listing.flush()

    def write(self, frame: StereoFrame) -> None:
        index = self._count
        write_image(self.directory / frame_name(index, "left"), frame.left)
        write_image(self.directory / frame_name(index, "right"), frame.right)
        right = "" if frame.right_timestamp is None else repr(frame.right_timestamp)
        self._listing.write(f"{index},{frame.timestamp!r},{right}\n")
        self._listing.flush()
        self._count += 1

    def close(self) -> None:
        if not self._listing.closed:
            self._listing.close()


# ---------------------------------------------------------------- the kinds


@dataclass(frozen=True)
class CameraContext:
    """What opening a source may need besides its spec: the cameras the host believes
    (`cameras`: image size, and what simulated cameras render with unless `true_cameras`
    says where they really are), the geometry the host plans with (`geometry`: the nominal a
    simulated world may add its manufacturing errors to), the rig's extensions (m, a
    callable: simulated cameras render the pose they give), the clock (s) that stamps
    simulated frames, a seed and the frame rate simulated cameras run at (`camera_rate`, Hz;
    None: their own)."""

    cameras: StereoCameras | None = None
    true_cameras: StereoCameras | None = None
    geometry: Geometry | None = None
    extensions: Callable[[], Sequence[float]] | None = None
    clock: Callable[[], float] = time.monotonic
    seed: int = 0
    camera_rate: float | None = None


@dataclass(frozen=True)
class CameraKind:
    """One kind of camera source: its usage (`sim:T`), what it is, and the functions (as
    "module:name", imported when used) that check an argument (InputError) and open it."""

    usage: str
    help: str
    check: str
    open: str
    simulated: bool = False


CAMERA_KINDS: dict[str, CameraKind] = {
    "opencv": CameraKind(
        "opencv:I,J",
        "two capture devices",
        "host.vision.sources:check_opencv",
        "host.vision.sources:open_opencv",
    ),
    "files": CameraKind(
        "files:DIR",
        "recorded stereo pairs",
        "host.vision.sources:check_files",
        "host.vision.sources:open_files",
    ),
    "sim": CameraKind(
        "sim:T",
        "cameras simulated from the extensions the legs report, on a rig of true geometry T, "
        "or sim:WORLD, a simulated world (ideal, lab, paper or a world file)",
        "host.sim.cameras:check",
        "host.sim.cameras:open_simulated",
        simulated=True,
    ),
}


def _resolve(target: str):
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class CameraSpec:
    """A parsed `--camera` spec: `kind` (a key of CAMERA_KINDS) and its `argument`."""

    text: str
    kind: str
    argument: str

    @property
    def simulated(self) -> bool:
        """True for sources that render a simulated rig (they need the rig's extensions)."""
        return CAMERA_KINDS[self.kind].simulated

    def open(self, context: CameraContext = CameraContext()) -> CameraSource:
        """The source, opened (JobError if the device cannot be opened)."""
        return _resolve(CAMERA_KINDS[self.kind].open)(self.argument, context)


def camera_kinds_help() -> str:
    """'opencv:I,J (two capture devices), files:DIR (...), sim:T (...)' for --help texts."""
    return ", ".join(f"{kind.usage} ({kind.help})" for kind in CAMERA_KINDS.values())


def parse_camera_spec(text: str) -> CameraSpec:
    """The spec of `opencv:I,J`, `files:DIR`, `sim:T`, ...; InputError for a bad one (the
    kind's own check runs too, e.g. that T is a valid geometry file), so a command refuses
    it before it opens a bus or starts a vision process."""
    kind, _, argument = text.partition(":")
    if kind not in CAMERA_KINDS:
        raise InputError(f"--camera {text}: expected {' or '.join(k.usage for k in CAMERA_KINDS.values())}")
    _resolve(CAMERA_KINDS[kind].check)(argument, text)
    return CameraSpec(text, kind, argument)


def open_camera_source(text: str, context: CameraContext = CameraContext()) -> CameraSource:
    """Parse `text` and open the source."""
    return parse_camera_spec(text).open(context)


def check_opencv(argument: str, text: str) -> None:
    parts = argument.split(",")
    if len(parts) != 2 or not all(part.strip().isdigit() for part in parts):
        raise InputError(f"--camera {text}: expected opencv:I,J with two device numbers")


def open_opencv(argument: str, context: CameraContext) -> OpenCVCameras:
    left, right = (int(part) for part in argument.split(","))
    return OpenCVCameras(left, right)


def check_files(argument: str, text: str) -> None:
    if not argument:
        raise InputError(f"--camera {text}: expected files:DIR")
    if not Path(argument).is_dir():
        raise InputError(f"files:{argument}: not a directory")


def open_files(argument: str, context: CameraContext) -> FileCameras:
    return FileCameras(argument)
