"""`stewart-calib stereo`: calibrate the stereo cameras from pairs of board images."""

from __future__ import annotations

import argparse
import sys

from calibration.boards import Board, detect, parse_board
from calibration.images import image_pairs, read_grey
from calibration.stereo import RMS_RATIO_NOTED, StereoCalibration, calibrate_stereo
from host.vision.cameras import cameras_from_dict, save_cameras
from stewart_common.cli import print_json
from stewart_common.files import check_output_file

NAME = "stereo"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="calibrate the stereo cameras from board image pairs",
        description="Find the board in every image pair, calibrate each camera (calibrateCamera), then the "
        "pair with the intrinsics fixed (stereoCalibrate), then refine everything jointly, and write "
        "the cameras file (docs/files.md) with the left camera as the reference frame until `register` runs. "
        "Views with outlier errors are reported and dropped. A chessboard's right views are numbered from the "
        "end of the board that agrees with the other pairs (a board can look the same turned 180 degrees) and "
        "reported when renumbered. A result whose pairs disagree about the cameras' relative pose (stereo RMS "
        "over 3x the cameras' own, or a pair's baseline far off), or whose views cannot say which end of the board "
        "is which (the board in the same place in every pair), is refused and nothing is written (exit 1). "
        "Progress and per-view errors go to stderr.",
    )
    parser.add_argument("--left", required=True, metavar="GLOB", help="left images, e.g. 'pairs/left_*.png'")
    parser.add_argument(
        "--right", required=True, metavar="GLOB", help="right images (paired with --left in sorted order)"
    )
    parser.add_argument(
        "--board",
        required=True,
        metavar="CxR",
        help="chessboard: inner corners, e.g. 9x6; with --charuco: squares, e.g. 10x7",
    )
    parser.add_argument("--square", required=True, type=float, metavar="M", help="square side, metres")
    parser.add_argument(
        "--charuco", metavar="DICT", help="a ChArUco board with this ArUco dictionary, e.g. DICT_5X5_100"
    )
    parser.add_argument(
        "--marker", type=float, metavar="M", help="ChArUco marker side, metres (default 0.75 x --square)"
    )
    parser.add_argument(
        "--refine",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="finally refine intrinsics and the pair's pose jointly (default); --no-refine holds each camera's "
        "own intrinsics, whose errors then go into the baseline (docs/calibration.md)",
    )
    parser.add_argument("--out", required=True, metavar="C", help="cameras file to write (YAML)")
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"rms_left": px, "rms_right": px, "rms_stereo": px, "baseline": m, "views": n, '
        '"dropped": [...], "renumbered": [...], "unpaired": [...], "classic_detector": [...], '
        '"refined": true|false}',
    )
    parser.set_defaults(handler=handle)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def detect_pairs(board: Board, pairs: list[tuple[str, str]]):
    """Detections per pair (None where the board was not found) and the image size."""
    size = None
    found = []
    for index, (left_path, right_path) in enumerate(pairs, start=1):
        row = []
        for path in (left_path, right_path):
            image = read_grey(path, size)
            size = (image.shape[1], image.shape[0])
            row.append(detect(board, image))
        counts = [
            "not found"
            if d is None
            else f"{len(d.ids)} corners" + (" (classic detector: the SB one missed it)" if d.classic else "")
            for d in row
        ]
        _log(f"[{index}/{len(pairs)}] {left_path}: {counts[0]}; {right_path}: {counts[1]}")
        found.append(tuple(row))
    return found, size


def handle(args) -> int:
    board = parse_board(args.board, args.square, args.charuco, args.marker)
    check_output_file(args.out, "--out")
    pairs = image_pairs(args.left, args.right)
    detections, size = detect_pairs(board, pairs)
    result = calibrate_stereo(board, detections, size, refine=args.refine, log=_log)
    _log_view_errors(result, pairs)
    cameras = cameras_from_dict(result.cameras_dict(), source=args.out)
    save_cameras(cameras, args.out, header=_header(result, args))
    classic = [
        path for pair, found in zip(pairs, detections) for path, d in zip(pair, found) if d and d.classic
    ]
    dropped = sorted(set(result.left.dropped) | set(result.right.dropped) | set(result.dropped))
    summary = {
        "rms_left": result.left.rms,
        "rms_right": result.right.rms,
        "rms_stereo": result.rms_stereo,
        "baseline": result.baseline,
        "views": len(result.view_errors),
        "dropped": [pairs[v][0] for v in dropped],
        "renumbered": [pairs[v][1] for v in result.renumbered],
        "unpaired": [pairs[v][0] for v in result.unpaired],
        "classic_detector": classic,
        "refined": result.refined,
    }
    if args.json:
        print_json(summary)
    else:
        notes = []
        if dropped:
            notes.append(f"{len(dropped)} dropped")
        if result.renumbered:
            notes.append(f"{len(result.renumbered)} renumbered")
        if result.unpaired:
            notes.append(f"{len(result.unpaired)} not seen by both cameras")
        if classic:
            notes.append(f"{len(classic)} images by the classic detector")
        if result.rms_ratio > RMS_RATIO_NOTED:
            notes.append(f"stereo {result.rms_ratio:.1f} x the cameras' RMS")
        print(
            f"RMS reprojection error: left {result.left.rms:.3f} px, right {result.right.rms:.3f} px, "
            f"stereo {result.rms_stereo:.3f} px over {summary['views']} of {len(pairs)} pairs"
            f"{' (' + ', '.join(notes) + ')' if notes else ''}; baseline {result.baseline * 1e3:.2f} mm"
        )
        print(f"wrote {args.out}")
    return 0


def _log_view_errors(result: StereoCalibration, pairs) -> None:
    _log("view  left [px]  right [px]  stereo L/R [px]  image")
    for view, (left_path, _) in enumerate(pairs):
        left = result.left.view_errors.get(view, result.left.dropped.get(view))
        right = result.right.view_errors.get(view, result.right.dropped.get(view))
        stereo = result.view_errors.get(view, result.dropped.get(view))
        cells = [f"{e:9.3f}" if e is not None else "        -" for e in (left, right)]
        pair = f"{stereo[0]:7.3f}/{stereo[1]:.3f}" if stereo is not None else "              -"
        note = (
            "  dropped"
            if view in result.left.dropped or view in result.right.dropped or view in result.dropped
            else ""
        )
        note += "  right view renumbered" if view in result.renumbered else ""
        note += "  not seen by both cameras" if view in result.unpaired else ""
        _log(f"{view + 1:4d}  {cells[0]}  {cells[1]}   {pair}  {left_path}{note}")


def _header(result: StereoCalibration, args) -> str:
    return (
        f"# Written by stewart-calib stereo from {args.left} and {args.right} ({len(result.view_errors)} pairs).\n"
        f"# RMS reprojection error: left {result.left.rms:.3f} px, right {result.right.rms:.3f} px, "
        f"stereo {result.rms_stereo:.3f} px; baseline {result.baseline:.5f} m; intrinsics "
        f"{'refined with the pair' if result.refined else 'held (--no-refine)'}.\n"
        "# Base frame = the left camera until `stewart-calib register` places the cameras.\n"
    )
