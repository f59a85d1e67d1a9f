"""`stewart-calib board`: a printable image of the calibration board."""

from __future__ import annotations

import math

from calibration.boards import parse_board
from stewart_common.errors import InputError
from stewart_common.files import check_output_file

NAME = "board"
INCH = 0.0254
#: The largest image side (px): 1.39 m at 300 dpi (the image of a 9x6 board of 0.1 m squares is 1.2 m wide).
MAX_SIDE = 16384
#: The default board: 9x6 inner corners of 20 mm squares, a 240 x 180 mm page with its margin,
#: which fits A4 and Letter in landscape inside a printer's margins.
DEFAULT_BOARD, DEFAULT_SQUARE = "9x6", 0.020
#: Paper sizes (width, height, m) and the margin a printer leaves unprinted on each side (m).
PAPERS = {"A4": (0.210, 0.297), "Letter": (0.2159, 0.2794)}
PRINTER_MARGIN = 0.00635
#: The fewest pixels a printed square may have (fewer and the squares' edges are not straight).
MIN_SQUARE_PIXELS = 8


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="write a printable board image (chessboard or ChArUco)",
        description="Write the board as a PNG to print at 100 % (with one square of white margin; the PNG "
        "records its resolution, so the squares print at --square). The default, a 9x6 chessboard of 20 mm "
        "squares, fits A4 and Letter in landscape. Chessboards have a white top-left square, which `stereo` "
        "relies on to order the corners. The squares are a whole number of pixels and the recorded resolution "
        "a whole number of pixels per metre, so the printed square is --square to within that rounding (the "
        "line printed says it). Measure the printed squares with a ruler and pass that to `stereo --square`.",
    )
    parser.add_argument(
        "--board",
        default=DEFAULT_BOARD,
        metavar="CxR",
        help=f"chessboard inner corners or ChArUco squares (default {DEFAULT_BOARD})",
    )
    parser.add_argument(
        "--square",
        default=DEFAULT_SQUARE,
        type=float,
        metavar="M",
        help=f"square side, metres (default {DEFAULT_SQUARE:g})",
    )
    parser.add_argument("--charuco", metavar="DICT", help="ChArUco dictionary, e.g. DICT_5X5_100")
    parser.add_argument("--marker", type=float, metavar="M", help="ChArUco marker side, metres")
    parser.add_argument("--dpi", type=float, default=300.0, help="printer resolution (default 300)")
    parser.add_argument(
        "--out", required=True, metavar="PNG", help=f"PNG file to write (at most {MAX_SIDE} px a side)"
    )
    parser.set_defaults(handler=handle)


def paper_fit(width: float, height: float) -> str:
    """Which PAPERS a page of `width` x `height` (m) prints on at 100 % inside the printer's
    margins, and in which orientation if only one: 'fits A4 (landscape) and Letter (landscape)'."""
    ways: dict[str, list[str]] = {}
    for name, (paper_width, paper_height) in PAPERS.items():
        across, down = paper_width - 2 * PRINTER_MARGIN, paper_height - 2 * PRINTER_MARGIN
        for orientation, (room_across, room_down) in (
            ("portrait", (across, down)),
            ("landscape", (down, across)),
        ):
            if width <= room_across and height <= room_down:
                ways.setdefault(name, []).append(orientation)
    if not ways:
        return f"larger than {' and '.join(PAPERS)}"
    return "fits " + " and ".join(
        name + ("" if len(found) == 2 else f" ({found[0]})") for name, found in ways.items()
    )


def handle(args) -> int:
    from host.vision.sources import write_image

    board = parse_board(args.board, args.square, args.charuco, args.marker)
    if not 0 < args.dpi < math.inf:
        raise InputError(f"--dpi: must be > 0 and finite, got {args.dpi}")
    check_output_file(args.out, "--out")
    if not args.out.lower().endswith(".png"):
        raise InputError(f"--out: {args.out}: the board is written as PNG (a name ending in .png)")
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
    pixels_per_metre = round(pixels / board.square)  # so that a square prints at --square
    write_image(args.out, image, pixels_per_metre=pixels_per_metre)
    printed = pixels / pixels_per_metre  # --square to within a pixel per metre's rounding
    across, down = board.squares
    page_width, page_height = pixels_across / pixels_per_metre, pixels_down / pixels_per_metre
    print(
        f"wrote {args.out}: {image.shape[1]}x{image.shape[0]} px at {pixels_per_metre * INCH:.1f} dpi "
        f"(recorded in the PNG); print at 100 %, no scaling: squares {printed * 1e3:.3f} mm ({pixels} px), "
        f"pattern {across * printed * 1e3:.1f} x {down * printed * 1e3:.1f} mm, page {page_width * 1e3:.0f} x "
        f"{page_height * 1e3:.0f} mm; {paper_fit(page_width, page_height)}; measure a row of squares and give "
        "stereo that as --square"
    )
    return 0
