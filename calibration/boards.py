"""Calibration boards: chessboards and ChArUco boards, their printable image, their corners in
the board frame, and corner detection in camera images.

Board frame (m): origin at the outer top-left corner of the squares, x along the columns,
y along the rows (down in the printed image), z = 0 on the board (into the board, right-handed).
ChArUco boards are OpenCV's (top-left square black); chessboards have a white top-left
square, so that corner 0 (top left, see detect) has a white square diagonally outside it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import cv2
import numpy as np

from stewart_common.errors import InputError

#: Largest half-window (px) and the criteria of the sub-pixel corner refinement.
SUBPIX_MAX = 11
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-5)
#: Fewest ChArUco corners a view must show to be used.
MIN_CHARUCO_CORNERS = 8


@dataclass(frozen=True)
class Board:
    """A chessboard with `columns` x `rows` inner corners (the OpenCV pattern size), or, with
    `dictionary` set, a ChArUco board of `columns` x `rows` squares. Lengths in metres."""

    columns: int
    rows: int
    square: float
    dictionary: str | None = None
    marker: float | None = None

    @property
    def charuco(self) -> bool:
        return self.dictionary is not None

    @property
    def symmetric(self) -> bool:
        """True for a chessboard that looks the same turned 180 degrees about its centre (odd
        squares across and down, i.e. an even number of inner corners across plus down): its
        four corner squares have one colour, so no image can say which end is corner 0."""
        return not self.charuco and (self.columns + self.rows) % 2 == 0

    @property
    def squares(self) -> tuple[int, int]:
        """(across, down) squares of the printed pattern."""
        return (self.columns, self.rows) if self.charuco else (self.columns + 1, self.rows + 1)

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the squared area, metres."""
        across, down = self.squares
        return across * self.square, down * self.square

    def corners(self) -> np.ndarray:
        """(M, 3) inner corners in the board frame, in detection id order (row by row)."""
        if self.charuco:
            return np.asarray(self.charuco_board().getChessboardCorners(), dtype=float).reshape(-1, 3)
        j, i = np.mgrid[0 : self.rows, 0 : self.columns]
        return np.column_stack(
            [(i.ravel() + 1) * self.square, (j.ravel() + 1) * self.square, np.zeros(i.size)]
        )

    def charuco_board(self):
        """The cv2.aruco.CharucoBoard (ChArUco boards only)."""
        if self.dictionary is None or self.marker is None:
            raise ValueError("Board.charuco_board: not a ChArUco board (no dictionary and marker size)")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square, self.marker, dictionary)

    def page(self, pixels_per_square: int, margin_squares: float = 1.0) -> tuple[int, int, int]:
        """(width, height, margin) in pixels of the printable image (the squares and a white margin)."""
        margin = int(round(margin_squares * pixels_per_square))
        across, down = self.squares
        return across * pixels_per_square + 2 * margin, down * pixels_per_square + 2 * margin, margin

    def image(self, pixels_per_square: int, margin_squares: float = 1.0) -> tuple[np.ndarray, int]:
        """A printable grey image of the board with a white margin, and the margin in pixels."""
        width, height, margin = self.page(pixels_per_square, margin_squares)
        across, down = self.squares
        if self.charuco:
            return self.charuco_board().generateImage((width, height), marginSize=margin), margin
        image = np.full((height, width), 255, np.uint8)
        for row in range(down):
            for column in range(across):
                if (row + column) % 2 == 1:
                    top, left = margin + row * pixels_per_square, margin + column * pixels_per_square
                    image[top : top + pixels_per_square, left : left + pixels_per_square] = 0
        return image, margin


def parse_board(text: str, square: float, charuco: str | None = None, marker: float | None = None) -> Board:
    """`--board 9x6 --square 0.025 [--charuco DICT_5X5_100 --marker 0.018]` -> Board."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise InputError(f"--board: expected COLUMNSxROWS such as 9x6, got {text!r}")
    columns, rows = int(match.group(1)), int(match.group(2))
    if not square > 0:
        raise InputError(f"--square: must be > 0 m, got {square}")
    if charuco is None:
        if min(columns, rows) < 3:
            raise InputError(f"--board: a chessboard needs at least 3x3 inner corners, got {text}")
        if columns == rows:
            raise InputError(f"--board: a square pattern ({text}) has no defined orientation; use e.g. 9x6")
        return Board(columns, rows, square)
    name = charuco.upper()
    name = name if name.startswith("DICT_") else "DICT_" + name
    if not hasattr(cv2.aruco, name):
        raise InputError(f"--charuco: unknown ArUco dictionary {charuco!r} (e.g. DICT_5X5_100)")
    if min(columns, rows) < 3:
        raise InputError(f"--board: a ChArUco board needs at least 3x3 squares, got {text}")
    marker = 0.75 * square if marker is None else marker
    if not 0 < marker < square:
        raise InputError(f"--marker: must be between 0 and --square ({square} m), got {marker}")
    board = Board(columns, rows, square, name, marker)
    needed = len(board.charuco_board().getIds())
    available = board.charuco_board().getDictionary().bytesList.shape[0]
    if needed > available:
        raise InputError(f"--charuco: {name} has {available} markers, a {text} board needs {needed}")
    return board


@dataclass(frozen=True)
class Detection:
    """Corners found in one image: ids index Board.corners(), pixels (K, 2); `classic` when
    findChessboardCornersSB missed the board and the older, less precise findChessboardCorners
    found it."""

    ids: np.ndarray
    pixels: np.ndarray
    classic: bool = False


def detect(board: Board, image: np.ndarray) -> Detection | None:
    """The board's corners in a grey or colour image, sub-pixel; None when not found."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if board.charuco:
        return _detect_charuco(board, grey)
    pattern = (board.columns, board.rows)
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    found, corners = cv2.findChessboardCornersSB(grey, pattern, flags=flags)
    classic = not found
    if classic:
        found, corners = cv2.findChessboardCorners(
            grey, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        if not found:
            return None
    found_at = np.asarray(corners, dtype=np.float32).reshape(-1, 1, 2)
    refined = cv2.cornerSubPix(grey, found_at, _subpix_window(board, found_at), (-1, -1), SUBPIX_CRITERIA)
    pixels = np.asarray(refined).reshape(-1, 2).astype(float)
    return Detection(np.arange(len(pixels)), _canonical_order(board, grey, pixels), classic)


def _subpix_window(board: Board, pixels: np.ndarray) -> tuple[int, int]:
    """cornerSubPix half-window (px): 40 % of the smallest corner spacing, within 2..SUBPIX_MAX.

    findChessboardCornersSB alone is a few tenths of a pixel off on sharp, noisy images;
    the gradient-based refinement brings it to a few hundredths, as long as the window stays
    inside the corner's own four squares."""
    grid = pixels.reshape(board.rows, board.columns, 2)
    spacing = min(
        np.min(np.linalg.norm(np.diff(grid, axis=0), axis=2)),
        np.min(np.linalg.norm(np.diff(grid, axis=1), axis=2)),
    )
    half = int(np.clip(0.4 * spacing, 2, SUBPIX_MAX))
    return half, half


def turned(board: Board, detection: Detection) -> Detection:
    """A chessboard detection numbered from the board's other end: corner k becomes corner M-1-k
    (M corners), what OpenCV reports for the board turned 180 degrees about its centre (its
    corner grid is the same)."""
    ids = board.columns * board.rows - 1 - detection.ids
    order = np.argsort(ids)
    return Detection(ids[order], detection.pixels[order], detection.classic)


def _canonical_order(board: Board, grey: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Chessboard corners ordered so that corner 0 has a white square diagonally outside it.

    OpenCV may start the grid from either end (a 180 degree turn): then the two stereo views
    of one board would not match. The board is printed with a white top-left square (see
    Board.image), so corner 0 is the one whose outer diagonal square is lighter than the square
    beside it on the board's edge; a grid found the other way round is reversed. A board whose
    top-left and bottom-right squares differ in colour (an odd number of inner corners across
    plus down) gets one numbering in every view whichever colour its top-left square is. A
    board whose corner squares all have one colour (Board.symmetric) looks the same either way
    round and its numbering here is arbitrary: stereo.number_consistently decides it from the
    pair's geometry instead."""
    grid = pixels.reshape(board.rows, board.columns, 2)
    first = grid[0, 0]
    outside = first + 0.5 * (first - grid[1, 1])  # centre of the square diagonally outside corner 0
    beside = first + 0.5 * (grid[0, 1] - grid[1, 0])  # centre of the square beside it, on the edge
    if _grey_at(grey, outside) < _grey_at(grey, beside):
        return pixels[::-1].copy()
    return pixels


def _grey_at(grey: np.ndarray, point: np.ndarray) -> float:
    """Mean grey level in a 3x3 patch around a point (clipped to the image)."""
    height, width = grey.shape
    u = int(np.clip(round(point[0]), 1, width - 2))
    v = int(np.clip(round(point[1]), 1, height - 2))
    return float(grey[v - 1 : v + 2, u - 1 : u + 2].mean())


def _detect_charuco(board: Board, grey: np.ndarray) -> Detection | None:
    detector = cv2.aruco.CharucoDetector(board.charuco_board())
    corners, ids, _, _ = detector.detectBoard(grey)
    if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
        return None
    ids = np.asarray(ids, dtype=int).ravel()
    pixels = np.asarray(corners, dtype=float).reshape(-1, 2)
    order = np.argsort(ids)
    return Detection(ids[order], pixels[order])
