"""`stewart-calib board`: a printable image of the calibration board."""

from __future__ import annotations

import cv2

from calibration.boards import parse_board
from common.errors import InputError, JobError

NAME = "board"
INCH = 0.0254


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="write a printable board image (chessboard or ChArUco)",
        description="Write the board as an image to print at --dpi (with one square of white margin). "
        "Chessboards have a white top-left square, which `stereo` relies on to order the corners. "
        "Measure the printed square with a ruler and pass that to `stereo --square`.",
    )
    parser.add_argument("--board", required=True, metavar="CxR", help="chessboard inner corners (9x6) or ChArUco squares")
    parser.add_argument("--square", required=True, type=float, metavar="M", help="square side, metres")
    parser.add_argument("--charuco", metavar="DICT", help="ChArUco dictionary, e.g. DICT_5X5_100")
    parser.add_argument("--marker", type=float, metavar="M", help="ChArUco marker side, metres")
    parser.add_argument("--dpi", type=float, default=300.0, help="printer resolution (default 300)")
    parser.add_argument("--out", required=True, metavar="PNG", help="image file to write")
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    board = parse_board(args.board, args.square, args.charuco, args.marker)
    if not args.dpi > 0:
        raise InputError(f"--dpi: must be > 0, got {args.dpi}")
    pixels = max(int(round(board.square / INCH * args.dpi)), 8)
    image, _ = board.image(pixels)
    if not cv2.imwrite(args.out, image):
        raise JobError(f"{args.out}: cannot write the image")
    width, height = board.size
    print(f"wrote {args.out}: {image.shape[1]}x{image.shape[0]} px; print at {args.dpi:g} dpi, no scaling: "
          f"squares {board.square * 1e3:g} mm, pattern {width * 1e3:g} x {height * 1e3:g} mm")
    return 0
