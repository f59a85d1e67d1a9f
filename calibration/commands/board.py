"""`stewart-calib board`: a printable image of the calibration board."""

from __future__ import annotations

import math

import cv2

from calibration.boards import parse_board
from stewart_common.errors import InputError
from stewart_common.files import check_output_file

NAME = "board"
INCH = 0.0254
#: The largest image side (px): 1.39 m at 300 dpi (the image of a 9x6 board of 0.1 m squares is 1.2 m wide).
MAX_SIDE = 16384
#: The fewest pixels a printed square may have (fewer and the squares' edges are not straight).
MIN_SQUARE_PIXELS = 8


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="write a printable board image (chessboard or ChArUco)",
        description="Write the board as an image to print at --dpi (with one square of white margin). "
        "Chessboards have a white top-left square. The squares are a whole number of pixels, so the printed "
        "square is --square to within half a pixel (the line printed says by how much). Measure the printed "
        "square with a ruler and pass that to `stereo --square`.",
    )
    parser.add_argument(
        "--board", required=True, metavar="CxR", help="chessboard inner corners (9x6) or ChArUco squares"
    )
    parser.add_argument("--square", required=True, type=float, metavar="M", help="square side, metres")
    parser.add_argument("--charuco", metavar="DICT", help="ChArUco dictionary, e.g. DICT_5X5_100")
    parser.add_argument("--marker", type=float, metavar="M", help="ChArUco marker side, metres")
    parser.add_argument("--dpi", type=float, default=300.0, help="printer resolution (default 300)")
    parser.add_argument(
        "--out", required=True, metavar="PNG", help=f"image file to write (at most {MAX_SIDE} px a side)"
    )
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    from host.vision.sources import write_image

    board = parse_board(args.board, args.square, args.charuco, args.marker)
    if not 0 < args.dpi < math.inf:
        raise InputError(f"--dpi: must be > 0 and finite, got {args.dpi}")
    check_output_file(args.out, "--out")
    if not cv2.haveImageWriter(args.out):
        raise InputError(f"--out: {args.out}: not an image file name OpenCV can write (use .png)")
    pixels = int(round(board.square / INCH * args.dpi))
    if pixels < MIN_SQUARE_PIXELS:
        raise InputError(
            f"--square {args.square:g} m at --dpi {args.dpi:g}: {pixels} px a square, "
            f"need at least {MIN_SQUARE_PIXELS} (a larger --square or --dpi)"
        )
    pixels_across, pixels_down, _ = board.page(pixels)
    if max(pixels_across, pixels_down) > MAX_SIDE:
        raise InputError(
            f"--square {args.square:g} m at --dpi {args.dpi:g}: the image would be "
            f"{pixels_across}x{pixels_down} px, more than {MAX_SIDE} px a side"
        )
    image, _ = board.image(pixels)
    write_image(args.out, image)
    printed = pixels / args.dpi * INCH  # a whole number of pixels: up to half a pixel off --square
    across, down = board.squares
    print(
        f"wrote {args.out}: {image.shape[1]}x{image.shape[0]} px; print at {args.dpi:g} dpi, no scaling: "
        f"squares {printed * 1e3:.3f} mm ({pixels} px), pattern {across * printed * 1e3:.1f} x "
        f"{down * printed * 1e3:.1f} mm; measure a row of squares and give stereo that as --square"
    )
    return 0
