"""Simulated cameras that behave like cameras (host.sim.cameras): when pairs are exposed and
delivered, their timestamps, trigger skew, lost pairs, motion blur, mount drift, the legs'
thermal growth, and lockstep vision taking each pair when it is delivered."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from host.geometry import load_geometry
from host.kinematics import extensions_batch
from host.packaged import paper_cameras, paper_rig
from host.sim.cameras import SimulatedCameras
from host.sim.rig import PoseFromExtensions
from host.sim.world import (
    CameraBehaviour,
    LegWarming,
    Lighting,
    Truth,
    load_world,
    truth_of,
)
from host.vision.cameras import load_cameras
from host.vision.feed import LockstepVision
from host.vision.meter import PoseMeter
from host.vision.sources import CameraContext, open_camera_source

GEOMETRY = load_geometry(paper_rig())
CAMERAS = load_cameras(paper_cameras())
TICK = 0.005  # s, one SYNC period


class Clock:
    """A clock the test moves; `sleep` moves it too (real time without waiting)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds


def moving_pose(t: float, speed: float) -> np.ndarray:
    """The platform sliding along x at `speed` m/s from x = -20 mm."""
    return np.array([-0.02 + speed * t, 0.0, 0.0, 0.0, 0.0, 0.0])


def cameras(speed: float = 0.05, **behaviour) -> tuple[SimulatedCameras, Clock]:
    clock = Clock()
    source = SimulatedCameras(
        GEOMETRY,
        CAMERAS,
        lambda: extensions_batch(GEOMETRY, moving_pose(clock.t, speed)[None])[0],
        clock,
        seed=1,
        behaviour=CameraBehaviour(**behaviour),
        sleep=clock.sleep,
    )
    return source, clock


def polled(source: SimulatedCameras, clock: Clock, seconds: float) -> list:
    """(poll time, frame) for every pair delivered while polling once per SYNC period."""
    found = []
    for tick in range(int(round(seconds / TICK)) + 1):
        clock.t = tick * TICK
        found.extend((clock.t, frame) for frame in source.poll(clock.t))
    return found


def test_pairs_arrive_latency_after_their_exposure_stamped_with_its_middle():
    source, clock = cameras(rate=50.0, exposure=0.002, latency=0.013)
    found = polled(source, clock, 1.0)
    stamps = np.array([frame.timestamp for _, frame in found])
    np.testing.assert_allclose(
        stamps, np.arange(1, len(stamps) + 1) / 50.0, atol=1e-12
    )  # k / rate from the first
    lateness = np.array([when - (frame.timestamp + 0.013) for when, frame in found])
    assert np.all(lateness >= -1e-9) and np.all(lateness < TICK)  # the first poll at or after the delivery
    assert len(found) == 49  # exposures at 20 .. 980 ms are delivered by 1 s; the one at 1 s is not yet


@pytest.mark.parametrize("rate", [30.0, 60.0])
def test_rates_that_do_not_divide_the_sync_rate(rate):
    source, clock = cameras(rate=rate, latency=0.004)
    found = polled(source, clock, 2.0)
    stamps = np.array([frame.timestamp for _, frame in found])
    assert len(stamps) == pytest.approx(2.0 * rate, abs=1)
    np.testing.assert_allclose(np.diff(stamps), 1.0 / rate, atol=1e-12)
    np.testing.assert_allclose(stamps * rate, np.round(stamps * rate), atol=1e-9)
    lateness = np.array([when - (frame.timestamp + 0.004) for when, frame in found])
    assert (
        np.all(lateness >= -1e-9) and np.all(lateness < TICK) and np.ptp(lateness) > 0.002
    )  # not on the SYNC grid


@pytest.mark.slow
def test_timestamps_carry_the_jitter_and_lost_pairs_never_arrive():
    source, clock = cameras(rate=50.0, latency=0.001, jitter=2e-4, drop=0.3)
    found = polled(source, clock, 8.0)
    stamps = np.array([frame.timestamp for _, frame in found])
    nominal = np.round(stamps * 50.0) / 50.0
    errors = stamps - nominal
    assert np.std(errors) == pytest.approx(2e-4, rel=0.2) and np.max(np.abs(errors)) <= 6e-4 + 1e-12
    exposed = 400  # 8 s at 50 Hz
    assert abs(len(found) - 0.7 * exposed) < 4 * np.sqrt(exposed * 0.3 * 0.7)
    assert np.max(np.diff(nominal)) >= 0.06 - 1e-9  # gaps where pairs were lost


def _noiseless(source: SimulatedCameras) -> SimulatedCameras:
    """The source with the sensor noise off, so images compare exactly with direct renders."""
    source.renderer._noise = [[], []]
    return source


def test_the_right_camera_exposes_skew_after_the_left():
    speed, skew = 0.2, 0.005
    source, clock = cameras(speed, rate=50.0, skew=skew, latency=skew)
    _noiseless(source)
    _t, frame = polled(source, clock, 0.1)[2]
    left_now = source.renderer.render_view(0, [moving_pose(frame.timestamp, speed)])
    right_now = source.renderer.render_view(1, [moving_pose(frame.timestamp, speed)])
    right_later = source.renderer.render_view(1, [moving_pose(frame.timestamp + skew, speed)])
    assert np.max(cv2.absdiff(frame.left, left_now)) <= 1
    assert np.max(cv2.absdiff(frame.right, right_later)) <= 1
    assert np.max(cv2.absdiff(frame.right, right_now)) > 20  # 1 mm later: the edges have moved


def _render_counts(source: SimulatedCameras) -> list:
    counts = []
    render = source.renderer.render_view

    def counted(view, poses, camera=None, gain=1.0):
        counts.append(len(poses))
        return render(view, poses, camera, gain)

    source.renderer.render_view = counted
    return counts


@pytest.mark.parametrize("speed", [0.0, 0.2])
def test_motion_blur_changes_a_moving_image_and_not_a_still_one(speed):
    source, clock = cameras(speed, rate=50.0, exposure=0.02, latency=0.02)
    _noiseless(source)
    counts = _render_counts(source)
    _, frame = polled(source, clock, 0.1)[1]
    instant = source.renderer.render_view(0, [moving_pose(frame.timestamp, speed)])
    difference = int(np.max(cv2.absdiff(frame.left, instant)))
    if speed == 0:
        assert counts[:4] == [1, 1, 1, 1] and difference == 0  # one render per image, the instant's
    else:
        assert min(counts[:4]) > 10 and difference > 20  # 4 mm in 20 ms: 1.6 px of smear
        assert abs(float(frame.left.astype(float).sum() - instant.astype(float).sum())) < 0.01 * instant.sum()


def test_read_waits_for_the_delivery_on_the_clock():
    source, clock = cameras(rate=25.0, exposure=0.004, latency=0.03)
    first = source.read()
    assert first.timestamp == pytest.approx(0.04) and clock.t == pytest.approx(0.07, abs=1e-9)
    second = source.read()
    assert second.timestamp == pytest.approx(0.08) and clock.t == pytest.approx(0.11, abs=1e-9)


def test_lockstep_vision_measures_each_pair_when_it_is_delivered_as_it_was_exposed():
    speed, latency = 0.05, 0.05
    source, clock = cameras(speed, rate=30.0, latency=latency)
    vision = LockstepVision(source, PoseMeter(GEOMETRY, CAMERAS), every=4, clock=clock)
    seen = []
    for tick in range(int(0.6 / TICK)):
        clock.t = tick * TICK
        seen.extend((clock.t, m) for m in vision.poll())
    assert len(seen) == pytest.approx((0.6 - latency) * 30, abs=1) and vision.failures == 0
    for when, measurement in seen:
        assert -1e-9 <= when - (measurement.timestamp + latency) < TICK
        exposed, delivered = moving_pose(measurement.timestamp, speed), moving_pose(when, speed)
        assert abs(measurement.pose[0] - exposed[0]) < 2e-4 < abs(measurement.pose[0] - delivered[0])


def test_mounts_drift_about_their_optical_centres_and_the_light_changes_slowly():
    source, _ = cameras(mount_drift=(1e-6, 2e-6))
    source.since_calibration = 100.0
    for view, (camera, drift) in enumerate(zip(source.cameras_at(50.0), (1e-6, 2e-6))):
        true = CAMERAS.views[view]
        angle = np.linalg.norm(cv2.Rodrigues(camera.R @ true.R.T)[0])
        assert angle == pytest.approx(drift * 150.0, rel=1e-6)
        np.testing.assert_allclose(camera.centre, true.centre, atol=1e-12)
    light = Lighting(amplitude=0.1, period=600.0)
    gains = [light.gain(t) for t in np.linspace(0, 600, 61)]
    assert max(gains) == pytest.approx(1.1) and min(gains) == pytest.approx(0.9)


def test_the_legs_thermal_growth_lifts_the_true_pose():
    truth = Truth(
        GEOMETRY, CAMERAS, legs=LegWarming(expansion=1.2e-5, warming=1e-3), since_calibration=1000.0
    )
    growth = truth.leg_growth(500.0)
    np.testing.assert_allclose(growth, GEOMETRY.leg_length_at_zero * 1.2e-5 * 1.5)  # 1500 s at 1 mK/s
    warm = PoseFromExtensions(GEOMETRY, truth.leg_growth)(np.zeros(6), 500.0)
    cold = PoseFromExtensions(GEOMETRY)(np.zeros(6))
    assert warm[2] - cold[2] > growth[0]  # legs at about 50 deg: the platform rises more than they grow
    np.testing.assert_allclose(warm[[0, 1, 3, 4, 5]], cold[[0, 1, 3, 4, 5]], atol=1e-7)


def test_the_sim_kind_takes_a_world_and_the_hosts_frame_rate():
    """`sim:lab`: the lab's true rig (nominal plus the seed's errors) seen by its true cameras,
    at the rate the host asks for; the host's board-calibrated cameras measure it to a fraction
    of a millimetre."""
    world = load_world("lab")
    host = load_cameras(world.host_cameras)
    truth = truth_of(world, GEOMETRY, seed=4)
    pose = np.array([0.03, -0.02, 0.01, 0.02, -0.01, 0.03])
    clock = Clock()
    context = CameraContext(
        cameras=host,
        geometry=GEOMETRY,
        extensions=lambda: extensions_batch(truth.geometry, pose[None])[0],
        clock=clock,
        seed=4,
        camera_rate=40.0,
    )
    source = open_camera_source("sim:lab", context)
    assert isinstance(source, SimulatedCameras) and source.behaviour.rate == 40.0
    assert source.behaviour.latency == world.cameras.latency
    frames = [frame for _, frame in polled(source, clock, 0.2)]
    np.testing.assert_allclose(
        np.diff([f.timestamp for f in frames]), 1 / 40.0, atol=6 * world.cameras.jitter + 1e-12
    )
    assert frames[0].left.shape == (1024, 1280)
    measured = PoseMeter(GEOMETRY, host).measure(frames[-1].left, frames[-1].right).pose
    assert np.max(np.abs(measured - pose)[:3]) < 5e-4
