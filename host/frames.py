"""Coordinate frames for commanding the platform the way PI's hexapod controllers do: a pivot
point (SPI), a work frame (KSW) and a tool frame (KST). Pure maths but for `load_frames`.

Frames and poses, SI units (m, rad), every rigid transform written as a pose
(x, y, z, alpha, beta, theta) with R = Rz(theta) Ry(beta) Rx(alpha), as everywhere:

- home convention (host.kinematics): the platform frame P relative to the home frame H
  (the base frame B lifted by home_height);
- `tool`: the tool frame T relative to the platform frame P (default: T = P);
- `work`: the work frame W relative to the base frame B (default None: W = H);
- `pivot`: a point c fixed in the platform frame P (m, default its origin).

A pose r = (x, y, z, alpha, beta, theta) *in the frames* says where the tool frame is in the
work frame: its orientation R(alpha, beta, theta) relative to W, rotating about the pivot,
and (x, y, z) the pivot's displacement in W from where it is when T coincides with W. With
c_T the pivot in tool coordinates: T_WT = Trans(t + c_T) Rot(R) Trans(-c_T). So changing only
the angles turns the platform about the pivot, which stays put; with the defaults a pose in
the frames is the home-convention pose itself.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from host.kinematics import pose_to_transform, transform_to_pose
from stewart_common.errors import InputError
from stewart_common.files import as_array, check_keys, read_yaml_mapping, to_plain

FIELDS = ("pivot", "work", "tool")


def _vector(value, length: int) -> np.ndarray:
    array = np.array(value, dtype=float).reshape(length)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Frames:
    """Pivot point (3,) m in the platform frame; work frame (6,) pose in the base frame, or
    None for the home frame; tool frame (6,) pose in the platform frame. Any sequences of
    numbers are accepted and kept as read-only arrays."""

    pivot: np.ndarray = field(default_factory=lambda: np.zeros(3))
    work: np.ndarray | None = None
    tool: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        object.__setattr__(self, "pivot", _vector(self.pivot, 3))
        object.__setattr__(self, "tool", _vector(self.tool, 6))
        if self.work is not None:
            object.__setattr__(self, "work", _vector(self.work, 6))

    def to_dict(self) -> dict:
        """Plain lists for JSON and YAML (`work` omitted when it is the home frame)."""
        data = {"pivot": self.pivot, "tool": self.tool}
        if self.work is not None:
            data["work"] = self.work
        return to_plain(data)


def frames_from_dict(data: dict, source: str = "<frames>") -> Frames:
    """Validate a parsed frames mapping (every key optional); InputError '<source>: <field>: ...'."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a mapping with keys {', '.join(FIELDS)}")
    check_keys(data, FIELDS, source)
    values = {}
    for name, length in (("pivot", 3), ("work", 6), ("tool", 6)):
        if data.get(name) is not None:
            values[name] = as_array(data[name], name, source, (length,))
    return Frames(**values)


def load_frames(path: str | os.PathLike) -> Frames:
    """Read and validate a frames YAML file: optional `pivot: [x, y, z]` (platform frame),
    `work: [x, y, z, alpha, beta, theta]` (in the base frame), `tool: [...]` (in the platform frame)."""
    return frames_from_dict(read_yaml_mapping(path), source=str(path))


def _work_in_base(frames: Frames, home_height: float) -> np.ndarray:
    """4x4 transform work -> base frame."""
    if frames.work is None:
        return pose_to_transform(np.zeros(6), home_height)
    return pose_to_transform(frames.work)


def _pivot_in_tool(frames: Frames) -> np.ndarray:
    """The pivot point in tool coordinates (3,), m."""
    tool = pose_to_transform(frames.tool)
    return tool[:3, :3].T @ (frames.pivot - tool[:3, 3])


def home_to_frames(pose, frames: Frames, home_height: float) -> np.ndarray:
    """A home-convention pose (6,) -> the same platform pose in `frames` (6,)."""
    platform_in_base = pose_to_transform(np.asarray(pose, dtype=float), home_height)
    tool_in_work = np.linalg.solve(
        _work_in_base(frames, home_height), platform_in_base @ pose_to_transform(frames.tool)
    )
    pivot = _pivot_in_tool(frames)
    rotation = tool_in_work[:3, :3]
    tool_in_work[:3, 3] += rotation @ pivot - pivot
    return transform_to_pose(tool_in_work)


def frames_to_home(pose, frames: Frames, home_height: float) -> np.ndarray:
    """A pose in `frames` (6,) -> the home-convention pose (6,) of the platform."""
    tool_in_work = pose_to_transform(np.asarray(pose, dtype=float))
    pivot = _pivot_in_tool(frames)
    tool_in_work[:3, 3] += pivot - tool_in_work[:3, :3] @ pivot
    platform_in_base = (
        _work_in_base(frames, home_height) @ tool_in_work @ np.linalg.inv(pose_to_transform(frames.tool))
    )
    return transform_to_pose(platform_in_base, home_height)


@dataclass(frozen=True)
class ToHome:
    """frames_to_home for one set of frames, a function of the pose alone: what a trajectory
    given in a frame is seen through (host.trajectory.Converted); it pickles, so the motion
    can be handed to serve's control process."""

    frames: Frames
    home_height: float

    def __call__(self, pose) -> np.ndarray:
        return frames_to_home(pose, self.frames, self.home_height)


def convert(pose, source: Frames, target: Frames, home_height: float) -> np.ndarray:
    """A pose given in `source` frames -> the same platform pose in `target` frames."""
    return home_to_frames(frames_to_home(pose, source, home_height), target, home_height)


def pivot_in_base(pose, frames: Frames, home_height: float) -> np.ndarray:
    """Where the pivot point is (3,), base frame, m, for a home-convention pose."""
    return pose_to_transform(np.asarray(pose, dtype=float), home_height)[:3] @ np.append(frames.pivot, 1.0)
