"""Camera pictures for the dashboard. The control process taps the frames a simulated or
in-process camera delivers (or takes the reduced copies a vision child process sends) and the
measurements made of them, and hands the web process a half-size copy of the newest pair a
few times a second while a dashboard watches; the web process draws the markers found (green
crosses) and the model at the measured pose (red: each marker's rim projected through the
camera, as the cameras should see it) and encodes small JPEGs."""

from __future__ import annotations

import base64

import cv2
import numpy as np

from host.vision.eccentricity import facing, marker_outlines, projected_markers

#: Pictures are sent at this fraction of the camera's size.
SCALE = 0.5
#: JPEG quality (0..100).
QUALITY = 70
#: Points of each marker's rim drawn; fixed-point bits of their pixel coordinates.
RIM_POINTS = 32
SHIFT = 4


class FrameTap:
    """A camera source (read/poll/close) that remembers the last pair it delivered."""

    def __init__(self, source) -> None:
        self.source = source
        self.last = None

    def read(self):
        self.last = self.source.read()
        return self.last

    def poll(self, now: float):
        frames = self.source.poll(now)
        if frames:
            self.last = frames[-1]
        return frames

    def close(self) -> None:
        self.source.close()


class MeasurementTap:
    """A vision feed (host.vision.feed) that remembers its newest measurement."""

    def __init__(self, feed) -> None:
        self.feed = feed
        self.last = None

    def poll(self) -> list:
        found = self.feed.poll()
        if found:
            self.last = found[-1]
        return found

    def __getattr__(self, name):
        return getattr(self.feed, name)


def picture_message(frames: FrameTap | None, measurements: MeasurementTap) -> dict | None:
    """{"images": two half-size uint8 arrays, "points": measured marker images (2, N, 2) px
    of the full image or None, "pose": the measured pose (6,) or None}, or None without a pair."""
    frame = frames.last if frames is not None else None
    if frame is None:
        return None
    last = measurements.last
    factor = SCALE / getattr(frame, "scale", 1.0)  # a vision child process sends pairs already reduced
    half = [
        image
        if factor == 1.0
        else cv2.resize(image, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
        for image in (frame.left, frame.right)
    ]
    points = None if last is None or last.image_points is None else np.asarray(last.image_points, float)
    return {"images": half, "points": points, "pose": None if last is None else np.asarray(last.pose, float)}


def draw_jpegs(message: dict, geometry, cameras) -> list[str]:
    """The pair as two data: URLs of JPEGs, the markers found and the model drawn on them."""
    urls = []
    for view, (image, camera) in enumerate(zip(message["images"], cameras.views)):
        picture = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        if message["pose"] is not None:
            centres, outlines, normals = marker_outlines(geometry, message["pose"], RIM_POINTS)
            seen = facing(camera, centres, normals)
            if seen.any():
                _, rims = projected_markers(camera, centres[seen], outlines[seen])
                rims = np.round(rims * SCALE * (1 << SHIFT)).astype(np.int32)
                cv2.polylines(picture, list(rims), True, (0, 0, 255), 1, cv2.LINE_AA, SHIFT)
        if message["points"] is not None:
            for u, v in message["points"][view] * SCALE:
                if np.isfinite(u) and np.isfinite(v):
                    cv2.drawMarker(
                        picture, (int(round(u)), int(round(v))), (0, 220, 0), cv2.MARKER_CROSS, 12, 1
                    )
        ok, data = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, QUALITY])
        urls.append(
            "data:image/jpeg;base64," + base64.b64encode(data.tobytes()).decode("ascii") if ok else ""
        )
    return urls
