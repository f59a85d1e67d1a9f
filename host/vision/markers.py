"""Finding the bright circular markers in one grey image, with sub-pixel centres.

The paper's two steps: full-frame detection when there is no track (on a reduced image, then
refined at full resolution), and region-of-interest tracking from predicted positions.
Two sub-pixel estimators: "centroid" (background-subtracted intensity centroid over a window
around the blob: unbiased under zero-mean noise and symmetric blur) and "ellipse" (a
least-squares ellipse through the sub-pixel crossings of the half-contrast level). Both
estimate the centroid of the marker's image, which the eccentricity correction then maps to
the image of the marker's centre. Coordinates in pixels, pixel centres at integers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

ESTIMATORS = ("centroid", "ellipse")
#: Percentiles (of the reduced image's histogram) taken as "background" and "marker" levels.
LOW_PERCENTILE, HIGH_PERCENTILE = 50.0, 99.9
_LEVEL_QUANTILES = np.array([LOW_PERCENTILE, HIGH_PERCENTILE]) / 100.0
#: Below this spread between those levels (grey levels) an image is called blank.
MIN_CONTRAST = 20.0
#: A detected blob must fill at least this fraction of its bounding box (an ellipse fills
#: pi/4 when axis-aligned, about 0.55 at 45 deg with axes 3:2).
MIN_FILL = 0.45
#: Tracking first looks this far (px) around the predicted box, beyond the margin.
NEAR = 3


@dataclass(frozen=True)
class Blob:
    """A bright blob: sub-pixel centre (x, y) px, area (px above the level), bounding box
    (x0, y0, x1, y1), exclusive end, px."""

    centre: np.ndarray
    area: float
    box: tuple[int, int, int, int]


@dataclass(frozen=True)
class DetectorSettings:
    """Sizes in full-resolution pixels. `scale`: full-frame detection runs on the image
    reduced by this factor. `margin`: window around a blob for the sub-pixel estimate (3 blur
    sigmas and more). `track_margin`: how far a marker's image may be from its prediction (px)."""

    min_area: float = 30.0
    max_area: float = 1e6
    scale: int = 1
    margin: int = 5
    track_margin: int = 16
    estimator: str = "centroid"


def to_grey(image: np.ndarray) -> np.ndarray:
    """A grey image from a grey, BGR or BGRA one (uint8)."""
    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY)


def grey_levels(small: np.ndarray) -> tuple[float, float, float]:
    """(background, marker, threshold) grey levels of an image (or its `reduce`d copy) from
    its histogram: the median, the 99.9th percentile, and halfway between them."""
    cumulative = cv2.calcHist([small], [0], None, [256], [0, 256]).ravel().cumsum()
    cumulative /= cumulative[-1]
    low, high = cumulative.searchsorted(_LEVEL_QUANTILES).tolist()
    return float(low), float(high), 0.5 * (low + high)


def reduce(image: np.ndarray, scale: int) -> np.ndarray:
    """Every `scale`-th pixel of every `scale`-th row (the markers are many pixels across, so
    this finds them as well as averaging would, at a tenth of the cost)."""
    if scale <= 1:
        return image
    return np.ascontiguousarray(image[::scale, ::scale])


def detect(
    image: np.ndarray, level: float, settings: DetectorSettings, small: np.ndarray | None = None
) -> list[Blob]:
    """Every marker-like blob above `level` in the whole image, refined to sub-pixel centres
    (`small`: the image already reduced by settings.scale, if at hand)."""
    scale = max(1, settings.scale)
    small = reduce(image, scale) if small is None else small
    _, binary = cv2.threshold(small, level, 255, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    grow = scale + settings.margin + 1
    rects = [cv2.boundingRect(contour) for contour in contours]
    reach = -(-grow // scale)  # the box's growth in reduced pixels, rounded up
    blobs = []
    for contour, (x, y, w, h) in zip(contours, rects):
        area = cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True)  # pixels, not centre-to-centre
        if not settings.min_area <= area * scale * scale <= settings.max_area or area < MIN_FILL * w * h:
            continue
        box = (x * scale - grow, y * scale - grow, (x + w) * scale + grow, (y + h) * scale + grow)
        # alone in its box on the reduced image: no labelling of the blobs at full resolution
        neighbours = sum(
            u < x + w + reach and u + p > x - reach and v < y + h + reach and v + q > y - reach
            for u, v, p, q in rects
        )
        if neighbours > 1 or settings.estimator != "centroid":
            blob = measure_window(image, box, level, settings, label=neighbours > 1)
        else:
            blob = _lone_blob(image, box, level, settings.margin)
        if blob is not None:
            blobs.append(blob)
    return blobs


def _lone_blob(image: np.ndarray, box: tuple[int, int, int, int], level: float, margin: int) -> Blob | None:
    """measure_window without labelling, for the centroid estimator, in fewer calls (the same
    Blob to the last bit)."""
    bounds = _search_window(image, box, 0)
    if bounds is None:
        return None
    x0, y0, x1, y1 = bounds
    found = _lone_centroid(image[y0:y1, x0:x1], (x0, y0), level, margin, None, (0.0, math.inf))
    return None if found is None else Blob(np.array(found[:2]), float(found[2]), found[3])


def track(
    image: np.ndarray,
    predicted: tuple[float, float],
    box: tuple[int, int, int, int],
    expected_area: float,
    contrast: float,
    settings: DetectorSettings,
) -> tuple[float, float] | None:
    """The sub-pixel centre (x, y) px of the blob at `predicted` (px) inside `box` grown by the
    track margin, or None when no blob of about `expected_area` (px) and at least 30 % of the
    expected `contrast` (grey levels above its surroundings) is there (hidden marker, lost
    track). The threshold is local: halfway between the window's border and its brightest
    pixel, so tracking follows exposure changes. The usual case, the marker where predicted,
    is found in a smaller window first: `box` grown by the margin and NEAR px (on the paper's
    cameras, 60 % of the pixels), with room for that marker only, so without labelling its
    blobs."""
    near = settings.margin + NEAR
    if settings.track_margin > near:
        if settings.estimator == "centroid":
            centre = _centroid_near(image, box, near, expected_area, contrast, settings.margin)
        else:
            blob = _track_within(image, predicted, box, near, expected_area, contrast, settings, label=False)
            centre = None if blob is None else (float(blob.centre[0]), float(blob.centre[1]))
        if centre is not None:
            return centre
    blob = _track_within(image, predicted, box, settings.track_margin, expected_area, contrast, settings)
    return None if blob is None else (float(blob.centre[0]), float(blob.centre[1]))


def _search_window(
    image: np.ndarray, box: tuple[int, int, int, int], grow: int
) -> tuple[int, int, int, int] | None:
    """`box` grown by `grow` px and clipped to the image (x0, y0, x1, y1), or None when less
    than 3 px remain either way."""
    height, width = image.shape
    x0, y0 = max(box[0] - grow, 0), max(box[1] - grow, 0)
    x1, y1 = min(box[2] + grow, width), min(box[3] + grow, height)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    return x0, y0, x1, y1


def _local_levels(window: np.ndarray, contrast: float) -> tuple[float, float] | None:
    """(background, threshold) grey levels of a search window: its border's median and
    halfway from there to its brightest pixel; None below 30 % of the marker `contrast`."""
    peak = cv2.minMaxLoc(window)[
        1
    ]  # first: it reads the window row by row, which the border median then finds cached
    border = _border_level(window)
    if peak - border < 0.3 * contrast:
        return None
    return border, 0.5 * (border + peak)


def _centroid_near(
    image: np.ndarray,
    box: tuple[int, int, int, int],
    grow: int,
    expected_area: float,
    contrast: float,
    margin: int,
) -> tuple[float, float] | None:
    """_track_within without labelling, for the centroid estimator, flat and without a Blob
    (the same centre to the last bit: the per-call overhead of its layers was a sixth of a
    marker's time): every pixel above the local level in `box` grown by `grow` px is the blob."""
    bounds = _search_window(image, box, grow)
    if bounds is None:
        return None
    x0, y0, x1, y1 = bounds
    window = image[y0:y1, x0:x1]
    levels = _local_levels(window, contrast)
    if levels is None:
        return None
    found = _lone_centroid(
        window, (x0, y0), levels[1], margin, levels[0], (0.4 * expected_area, 2.5 * expected_area)
    )
    return None if found is None else found[:2]


def _lone_centroid(
    window: np.ndarray,
    origin: tuple[int, int],
    level: float,
    margin: int,
    background: float | None,
    area_range: tuple[float, float],
) -> tuple[float, float, int, tuple[int, int, int, int]] | None:
    """measure_window's centroid of every pixel above `level` in `window` (whose first pixel
    is at `origin` (x, y) px in the image) taken as one blob: (x, y px, area px, bounding box
    (x0, y0, x1, y1) px), or None (as measure_window)."""
    binary = cv2.threshold(window, level, 1, cv2.THRESH_BINARY)[1]
    area = cv2.countNonZero(binary)
    if area == 0 or not area_range[0] <= area <= area_range[1]:
        return None
    bx, by, bw, bh = cv2.boundingRect(binary)
    wx0, wy0, wx1, wy1 = bx - margin, by - margin, bx + bw + margin, by + bh + margin
    height, width = window.shape
    if wx0 < 0 or wy0 < 0 or wx1 > width or wy1 > height:
        return None
    inner = window[wy0:wy1, wx0:wx1]
    centre = _centroid(inner, _border_level(inner) if background is None else background)
    if centre is None:
        return None
    x0, y0 = origin
    return (
        centre[0] + (x0 + wx0),
        centre[1] + (y0 + wy0),
        area,
        (x0 + bx, y0 + by, x0 + bx + bw, y0 + by + bh),
    )


def _track_within(
    image: np.ndarray,
    predicted: tuple[float, float],
    box: tuple[int, int, int, int],
    grow: int,
    expected_area: float,
    contrast: float,
    settings: DetectorSettings,
    label: bool = True,
) -> Blob | None:
    """track's search in `box` grown by `grow` px (`label`: as for measure_window)."""
    bounds = _search_window(image, box, grow)
    if bounds is None:
        return None
    x0, y0, x1, y1 = bounds
    levels = _local_levels(image[y0:y1, x0:x1], contrast)
    if levels is None:
        return None
    border, level = levels
    return measure_window(
        image,
        bounds,
        level,
        settings,
        predicted=predicted,
        area_range=(0.4 * expected_area, 2.5 * expected_area),
        label=label,
        background=border,
    )


def measure_window(
    image: np.ndarray,
    box: tuple[int, int, int, int],
    level: float,
    settings: DetectorSettings,
    predicted: tuple[float, float] | None = None,
    area_range: tuple[float, float] | None = None,
    label: bool = True,
    background: float | None = None,
) -> Blob | None:
    """The sub-pixel centre of one blob inside `box` (x0, y0, x1, y1): the one under
    `predicted` if given, else the largest (within `area_range` px if given). Other bright
    blobs nearby are masked out; with `label` False, every pixel above `level` is taken as the
    blob (a box with room for the one only). `background`: the grey level around the blob if
    known (tracking: the border of the box), else the median of its window's border. None
    when there is none, or its window (the blob grown by the margin) leaves the box or the
    image."""
    height, width = image.shape
    x0, y0, x1, y1 = max(box[0], 0), max(box[1], 0), min(box[2], width), min(box[3], height)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    _, binary = cv2.threshold(image[y0:y1, x0:x1], level, 1, cv2.THRESH_BINARY)
    # unlabelled, the window is taken as one blob: the binary image is its labels (1 the blob)
    count, labels = cv2.connectedComponents(binary, connectivity=8) if label else (2, binary)
    if count < 2:
        return None
    if count == 2:  # the usual case: one blob, no bookkeeping
        area, mask = cv2.countNonZero(binary), binary
        if area == 0 or (area_range is not None and not area_range[0] <= area <= area_range[1]):
            return None
    else:
        areas = np.bincount(labels.ravel(), minlength=count)
        areas[0] = 0
        if area_range is not None:
            areas[(areas < area_range[0]) | (areas > area_range[1])] = 0
        main = int(np.argmax(areas))
        if predicted is not None:
            px, py = round(predicted[0]) - x0, round(predicted[1]) - y0
            if 0 <= px < x1 - x0 and 0 <= py < y1 - y0 and areas[labels[py, px]] > 0:
                main = int(labels[py, px])
        area = int(areas[main])
        if area == 0:
            return None
        mask = (labels == main).astype(np.uint8)
    bx, by, bw, bh = cv2.boundingRect(mask)
    m = settings.margin
    wx0, wy0, wx1, wy1 = bx - m, by - m, bx + bw + m, by + bh + m
    if wx0 < 0 or wy0 < 0 or wx1 > x1 - x0 or wy1 > y1 - y0:
        return None
    window = image[y0 + wy0 : y0 + wy1, x0 + wx0 : x0 + wx1]
    if background is None:
        background = _border_level(window)
    if count > 2:
        others = labels[wy0:wy1, wx0:wx1]
        others = ((others > 0) & (others != main)).astype(np.uint8)
        if others.any():
            spill = cv2.dilate(others, np.ones((2 * m + 1, 2 * m + 1), np.uint8))
            window = window.copy()
            window[spill > 0] = background
    if settings.estimator == "ellipse":
        centre = _ellipse_centre(window, 0.5 * (background + cv2.minMaxLoc(window)[1]))
    else:
        centre = _centroid(window, background)
    if centre is None:
        return None
    return Blob(
        np.array((centre[0] + (x0 + wx0), centre[1] + (y0 + wy0))),
        float(area),
        (x0 + bx, y0 + by, x0 + bx + bw, y0 + by + bh),
    )


def _border_level(window: np.ndarray) -> float:
    """The median grey level of a window's outermost pixels (the upper one of an even count):
    the first and last rows beside the columns between them, two slices rather than four."""
    height, width = window.shape
    if height < 2 or width < 2:  # one pixel thin (a margin of 0): the four edges one by one
        ring = np.concatenate([window[0], window[-1], window[1:-1, 0], window[1:-1, -1]])
    else:
        ring = np.concatenate((window[:: height - 1], window[1:-1, :: width - 1].T), axis=1).ravel()
    middle = len(ring) // 2
    ring.partition(middle)
    return float(ring[middle])


def _centroid(window: np.ndarray, background: float) -> tuple[float, float] | None:
    """The intensity centroid (x, y) of `window` - `background` (px, in the window), from the
    moments of the uint8 window itself: sum(w - b) x = m10 - b n (width - 1) / 2, and so on."""
    moments = cv2.moments(window)
    height, width = window.shape
    count = background * height * width
    mass = moments["m00"] - count
    if mass <= 0:
        return None
    return (moments["m10"] - count * 0.5 * (width - 1)) / mass, (
        moments["m01"] - count * 0.5 * (height - 1)
    ) / mass


#: The four neighbours of a pixel, (dx, dy).
_NEIGHBOURS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def _ellipse_centre(window: np.ndarray, level: float) -> tuple[float, float] | None:
    """Centre (x, y) of the ellipse fitted (OpenCV, direct least squares) to the sub-pixel
    crossings of `level` between the blob's outer boundary pixels and their outside neighbours
    (those outside the window never count: they are read from a border above the level).
    Gathers by `take`, several times quicker than fancy indexing on arrays this small."""
    width = window.shape[1]
    _, above = cv2.threshold(window, level, 1, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(above, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    boundary = max(contours, key=len).reshape(-1, 2)
    grey = cv2.copyMakeBorder(window, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=255).ravel()
    index = (boundary[:, 1] + 1) * (width + 2) + (boundary[:, 0] + 1)
    inner = grey.take(index) - level
    outer = (
        grey.take(index + np.array([[1], [-1], [width + 2], [-width - 2]])) - level
    )  # (4, n) per neighbour
    crossing = np.flatnonzero(outer <= 0)
    direction, pixel = np.divmod(crossing, len(boundary))
    crossed_inner = inner.take(pixel)
    fraction = crossed_inner / (crossed_inner - outer.take(crossing))
    points = _NEIGHBOURS.take(direction, axis=0)
    points *= fraction[:, None]
    points += boundary.take(pixel, axis=0)
    if len(points) < 6:
        return None
    (cx, cy), _, _ = cv2.fitEllipseDirect(points.astype(np.float32))
    return cx, cy
