"""`stewart-host wave`: the wave generator of the running server, a periodic motion of one
axis, and the platform's response to it."""

from __future__ import annotations

import math

from host.commands.clientcli import (
    add_client_options,
    add_record_option,
    check_record_file,
    connect,
    report,
    save_recording,
)
from host.kinematics import POSE_AXES
from host.wave import SHAPES, make_wave

NAME = "wave"
#: The names a wave's checks give its arguments, as this command's options.
OPTIONS = {name: f"--{name}" for name in ("axis", "amplitude", "frequency", "cycles", "shape", "offset")}


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="a periodic motion of one axis and the platform's response (a running stewart-host serve)",
        description="Move one axis periodically about the pose where the platform comes to rest (after the moves "
        "already asked for; --offset shifts the centre, reached by a lead-in): --cycles full cycles of --amplitude "
        "at --frequency, faded in and out over 1 s each, checked whole against the workspace, the cameras' views "
        "and the legs' speed and acceleration before anything moves. Then print the response measured over the "
        "full cycles: the amplitude the platform moved with, the amplitude ratio and phase lag of the fundamental "
        "(the measured pose at its images' exposure against the wave), the RMS tracking error; with serve --sim "
        "the same for the true pose. --json: SI units (m or rad, Hz, phase lags in rad).",
    )
    parser.add_argument("--axis", required=True, help=f"the axis that moves: {', '.join(POSE_AXES)}")
    parser.add_argument("--amplitude", required=True, type=float, metavar="A", help="m (x, y, z) or rad")
    parser.add_argument("--frequency", required=True, type=float, metavar="HZ", help="Hz")
    parser.add_argument(
        "--cycles", required=True, type=int, metavar="N", help="full cycles (after the fade-in)"
    )
    parser.add_argument(
        "--offset", type=float, default=0.0, metavar="O", help="centre's offset on the axis (m or rad)"
    )
    parser.add_argument("--frame", default="home", help="the frame whose axis moves (default home)")
    parser.add_argument("--shape", default="sine", help=f"{' or '.join(SHAPES)} (default sine)")
    add_record_option(parser, "the wave")
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    # the arguments are checked here before a server is looked for (the server checks them again)
    make_wave(
        [0.0] * 6, args.axis, args.amplitude, args.frequency, args.cycles, args.shape, args.offset, OPTIONS
    )
    check_record_file(args.record)
    rig = connect(args)
    found = rig.wave(
        args.axis,
        args.amplitude,
        args.frequency,
        args.cycles,
        offset=args.offset,
        frame=args.frame,
        shape=args.shape,
        record=True if args.record else None,
    )
    if args.record:
        save_recording(rig.recording(), args.record)
    report(args, found, _lines(found) + ([f"recorded  {args.record}"] if args.record else []))
    return 0


def _lines(found: dict) -> list[str]:
    """The response for people: mm or mrad, degrees."""
    unit, scale = ("mm", 1e3) if found["axis"] in ("x", "y", "z") else ("mrad", 1e3)
    head = (
        f"wave      {found['axis']} ({found['frame']}) {found['shape']} {found['frequency']:g} Hz, "
        f"{found['cycles']} cycles"
    )
    lines = [head]
    for label, prefix in (("measured", ""), ("true", "true_")):
        if f"{prefix}amplitude_ratio" not in found:
            continue
        amplitude = found["measured_amplitude" if not prefix else "true_amplitude"]
        lines.append(
            f"{label:<10}amplitude {amplitude * scale:.4f} {unit} of {found['asked_amplitude'] * scale:.4f} "
            f"(ratio {found[f'{prefix}amplitude_ratio']:.4f}), lag {math.degrees(found[f'{prefix}phase_lag']):.2f} deg, "
            f"RMS error {found[f'{prefix}rms_error'] * scale:.4f} {unit}"
        )
    return lines
