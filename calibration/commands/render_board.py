"""`stewart-calib render-board`: board views as a given camera pair sees them, rendered."""

from __future__ import annotations

from dataclasses import replace

from calibration.boards import parse_board
from stewart_common.cli import print_json, seed
from stewart_common.errors import InputError, JobError
from stewart_common.files import check_output_folder

NAME = "render-board"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="render board image pairs as a camera pair sees them (simulation)",
        description="Render --views pairs of the board as the cameras of --cameras (in the base frame, e.g. a "
        "simulated world's true cameras) see it where they look (the platform's distance), at random places "
        "within ±0.3 m of that point, tilted and turned, wholly inside both images; with the optics' blur and "
        "the sensor's noise. Writes DIR/left_NN.png and DIR/right_NN.png for `stewart-calib stereo`.",
    )
    parser.add_argument(
        "--cameras", required=True, metavar="TC", help="the cameras that see the board (cameras file)"
    )
    parser.add_argument(
        "--board", required=True, metavar="CxR", help="chessboard inner corners (9x6) or ChArUco squares"
    )
    parser.add_argument(
        "--square", required=True, type=float, metavar="M", help="square side, metres (as measured)"
    )
    parser.add_argument(
        "--printed-square",
        type=float,
        metavar="M",
        help="the square side really printed, metres (default --square): a ruler's error",
    )
    parser.add_argument("--charuco", metavar="DICT", help="ChArUco dictionary, e.g. DICT_5X5_100")
    parser.add_argument("--marker", type=float, metavar="M", help="ChArUco marker side, metres")
    parser.add_argument(
        "--views", type=int, default=20, metavar="N", help="image pairs to render (default 20)"
    )
    parser.add_argument(
        "--blur", type=float, default=0.7, metavar="PX", help="optics' Gaussian sigma, px (default 0.7)"
    )
    parser.add_argument(
        "--noise", type=float, default=2.0, metavar="GREY", help="sensor noise sigma (default 2)"
    )
    parser.add_argument(
        "--seed", type=seed, default=0, help="seed of the board's places and the noise (default 0)"
    )
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="folder to write the pairs to (made if missing)"
    )
    parser.add_argument("--json", action="store_true", help='print {"pairs": n, "left": GLOB, "right": GLOB}')
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    from calibration.render import RenderNoise, facing_board_poses, render_stereo_views, sim_cameras
    from host.vision.cameras import load_cameras
    from host.vision.sources import write_image

    board = parse_board(args.board, args.square, args.charuco, args.marker)
    printed = args.square if args.printed_square is None else args.printed_square
    if not printed > 0:
        raise InputError(f"--printed-square: must be > 0 m, got {printed}")
    if args.views < 1:
        raise InputError(f"--views: must be >= 1, got {args.views}")
    for option, value in (("--blur", args.blur), ("--noise", args.noise)):
        if not value >= 0:
            raise InputError(f"{option}: must be >= 0, got {value}")
    cameras = load_cameras(args.cameras)
    out = check_output_folder(args.out, "--out")
    scale = printed / args.square
    drawn = replace(board, square=printed, marker=None if board.marker is None else board.marker * scale)
    try:
        pairs, _ = render_stereo_views(
            drawn,
            sim_cameras(cameras),
            args.views,
            args.seed,
            RenderNoise(blur=args.blur, noise=args.noise),
            place=facing_board_poses,
        )
    except ValueError as exc:
        raise JobError(f"{args.cameras}: {exc}") from None
    width = len(str(len(pairs)))
    for index, (left, right) in enumerate(pairs, start=1):
        write_image(out / f"left_{index:0{width}d}.png", left)
        write_image(out / f"right_{index:0{width}d}.png", right)
    summary = {"pairs": len(pairs), "left": str(out / "left_*.png"), "right": str(out / "right_*.png")}
    if args.json:
        print_json(summary)
    else:
        print(
            f"wrote {len(pairs)} pairs to {out}; calibrate with: stewart-calib stereo --left '{summary['left']}' "
            f"--right '{summary['right']}' --board {args.board} --square {args.square:g} --out C.yaml"
        )
    return 0
