"""Camera sources: recorded sessions (write, replay), simulated cameras, source specs."""

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from host.geometry import load_geometry
from host.kinematics import extensions_batch
from host.sim.cameras import SimulatedCameras
from host.sim.render import StereoRenderer
from host.vision.cameras import load_cameras
from host.vision.meter import PoseMeter
from host.vision.sources import (
    CameraContext,
    EndOfFrames,
    FileCameras,
    FrameRecorder,
    OpenCVCameras,
    StereoFrame,
    open_camera_source,
    read_image,
)
from stewart_common.errors import InputError, JobError

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY_FILE = ROOT / "examples" / "paper-rig.yaml"
GEOMETRY = load_geometry(GEOMETRY_FILE)
CAMERAS = load_cameras(ROOT / "examples" / "paper-cameras.yaml")
POSE = np.array([0.05, 0.02, -0.01, 0.02, 0.03, -0.05])


def _frames(count):
    renderer = StereoRenderer(GEOMETRY, CAMERAS, seed=2)
    return [StereoFrame(0.1 * i + 5.0, *renderer.render(POSE * (1 + 0.1 * i))) for i in range(count)]


def test_recorded_session_replays_exactly(tmp_path):
    frames = _frames(3)
    frames[1] = replace(frames[1], right_timestamp=frames[1].timestamp + 0.005)  # each view stamped
    with FrameRecorder(tmp_path / "session") as recorder:
        for frame in frames:
            recorder.write(frame)
    source = open_camera_source(f"files:{tmp_path / 'session'}")
    assert len(source) == 3
    for frame in frames:
        replayed = source.read()
        assert replayed.timestamp == frame.timestamp and replayed.right_timestamp == frame.right_timestamp
        np.testing.assert_array_equal(replayed.left, frame.left)
        np.testing.assert_array_equal(replayed.right, frame.right)
    with pytest.raises(EndOfFrames, match="no more frames after 3 pairs"):
        source.read()
    source.close()


def test_pairs_without_a_listing_replay_in_name_order(tmp_path):
    frames = _frames(2)
    for name, frame in zip(("b", "a"), frames):
        cv2.imwrite(str(tmp_path / f"{name}_left.png"), frame.left)
        cv2.imwrite(str(tmp_path / f"{name}_right.png"), frame.right)
    cv2.imwrite(str(tmp_path / "c_left.png"), frames[0].left)  # no right partner: skipped
    source = FileCameras(tmp_path)
    first = source.read()
    assert first.timestamp == 0.0
    np.testing.assert_array_equal(first.left, frames[1].left)
    assert len(source) == 2


def test_replayed_frames_measure_like_live_ones(tmp_path):
    frames = _frames(1)
    recorder = FrameRecorder(tmp_path)
    recorder.write(frames[0])
    replayed = FileCameras(tmp_path).read()
    meter = PoseMeter(GEOMETRY, CAMERAS)
    live = meter.measure(frames[0].left, frames[0].right).pose
    meter.reset()
    np.testing.assert_array_equal(meter.measure(replayed.left, replayed.right).pose, live)


def test_simulated_cameras_render_the_rig_at_its_extensions():
    calls = []

    def extensions():
        calls.append(1)
        return extensions_batch(GEOMETRY, POSE[None])[0]

    context = CameraContext(cameras=CAMERAS, extensions=extensions, clock=lambda: 12.5)
    source = open_camera_source(f"sim:{GEOMETRY_FILE}", context)
    assert isinstance(source, SimulatedCameras)
    frame = source.read()
    assert frame.timestamp == 12.5 and calls == [1]
    measured = PoseMeter(GEOMETRY, CAMERAS).measure(frame.left, frame.right).pose
    assert np.max(np.abs(measured - POSE)[:3]) < 1e-4


@pytest.mark.parametrize(
    "spec, message",
    [
        ("webcam:0", "expected opencv:I,J or files:DIR or sim:T"),
        ("opencv:0", "expected opencv:I,J with two device numbers"),
        ("opencv:a,b", "expected opencv:I,J"),
        ("files:", "expected files:DIR"),
        ("files:/nonexistent/dir", "not a directory"),
        ("sim:", "expected sim:T"),
        ("sim:examples/paper-rig.yaml", "need a cameras file"),
        ("sim:/nonexistent.yaml", "file not found"),
    ],
)
def test_bad_specs_are_input_errors(spec, message):
    with pytest.raises(InputError, match=message):
        open_camera_source(spec)


def test_empty_session_and_bad_listing(tmp_path):
    with pytest.raises(InputError, match="no stereo pairs"):
        FileCameras(tmp_path)
    (tmp_path / "frames.csv").write_text("index,timestamp\n0,zero\n")
    with pytest.raises(InputError, match=r"frames\.csv: line 2: expected columns index,timestamp"):
        FileCameras(tmp_path)


def test_missing_capture_devices_are_a_job_error():
    with pytest.raises(JobError, match="cannot open capture device 97"):
        open_camera_source("opencv:97,98")


def test_image_files(tmp_path):
    with pytest.raises(InputError, match="image file not found"):
        read_image(tmp_path / "none.png")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png")
    with pytest.raises(JobError, match="unreadable image"):
        read_image(junk)


def test_a_recording_cut_short_replays_its_complete_pairs(tmp_path):
    frames = _frames(2)
    recorder = FrameRecorder(tmp_path)
    for frame in frames:
        recorder.write(frame)
    recorder.close()
    listing = tmp_path / "frames.csv"
    listing.write_text(listing.read_text() + "2,5.2")  # the crash came while writing line 3
    source = FileCameras(tmp_path)
    assert len(source) == 2
    assert source.read().timestamp == frames[0].timestamp


def test_a_listed_frame_that_is_gone_is_a_job_error(tmp_path):
    recorder = FrameRecorder(tmp_path)
    recorder.write(_frames(1)[0])
    recorder.close()
    (tmp_path / "000000_right.png").unlink()
    with pytest.raises(JobError, match=r"frame 0: 000000_right\.png is missing"):
        FileCameras(tmp_path).read()


class _FakeCapture:
    def __init__(self, index, log):
        self.index, self.log = index, log

    def isOpened(self):  # noqa: N802 (cv2.VideoCapture's name)
        return True

    def grab(self):
        self.log.append(("grab", self.index))
        return True

    def retrieve(self):
        self.log.append(("retrieve", self.index))
        return True, np.full((4, 6, 3), 10 * self.index, np.uint8)

    def release(self):
        self.log.append(("release", self.index))


def test_opencv_pair_grabs_both_before_retrieving():
    log = []
    times = iter([1.0, 1.004])
    with OpenCVCameras(
        2, 5, clock=lambda: next(times), open_capture=lambda i: _FakeCapture(i, log)
    ) as cameras:
        frame = cameras.read()
    assert log == [("grab", 2), ("grab", 5), ("retrieve", 2), ("retrieve", 5), ("release", 2), ("release", 5)]
    assert frame.timestamp == pytest.approx(1.002)
    assert frame.left.shape == (4, 6) and frame.right[0, 0] == 50
