"""Writes protocol/stewart.dbc from the frame table (protocol/frames.py): `python -m protocol.dbcgen [PATH]`;
`python -m protocol.dbcgen --spec` prints the frame and signal tables SPEC.md carries.

The DBC is the contract; this module only avoids typing the six per-node copies of each frame
by hand. A test checks the committed stewart.dbc equals what this module writes.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from protocol.codec import snake
from protocol.frames import HOST, KINDS, LINKS, NODE_IDS, PROTOCOL_VERSION, TABLES, Kind

NODE_COMMENTS = {
    HOST: "Host computer: kinematics, vision, SYNC master",
    **{link: f"Link microcontroller of leg {n}, node id {n}" for n, link in zip(NODE_IDS, LINKS)},
}


def _num(x: float) -> str:
    """A number as the DBC writes it (shortest repr, no trailing .0)."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def frames() -> list[tuple[int, str, Kind, str, list[str]]]:
    """(frame id, message name, kind, sender, receivers) of every frame, by id."""
    out = []
    for kind in KINDS:
        for node in NODE_IDS if kind.per_node else (0,):
            fid = kind.base_id + node
            name = f"{kind.name}_{node}" if kind.per_node else kind.name
            link = [f"LINK{node}"] if kind.per_node else list(LINKS)
            sender, receivers = (HOST, link) if kind.from_host else (link[0], [HOST])
            out.append((fid, name, kind, sender, receivers))
    return sorted(out, key=lambda f: f[0])


def render() -> str:
    """The whole DBC text."""
    rows = frames()
    lines = [
        f'VERSION "stewart-{PROTOCOL_VERSION}"',
        "",
        "NS_ :",
        "\tCM_",
        "\tBA_DEF_",
        "\tBA_",
        "\tVAL_",
        "\tBA_DEF_DEF_",
        "\tSIG_VALTYPE_",
        "",
        "BS_:",
        "",
        f"BU_: {HOST} {' '.join(LINKS)}",
        "",
    ]
    for fid, name, kind, sender, receivers in rows:
        lines.append(f"BO_ {fid} {name}: {kind.dlc} {sender}")
        for s in kind.signals:
            lo, hi = s.limits()
            sign = "-" if s.signed or s.is_float else "+"
            lines.append(
                f" SG_ {s.name} : {s.start}|{s.length}@1{sign} ({_num(s.scale)},0) "
                f'[{_num(lo)}|{_num(hi)}] "{s.unit}" {",".join(receivers)}'
            )
        lines.append("")
    lines.append(f'CM_ "Stewart platform CAN protocol version {PROTOCOL_VERSION}, see protocol/SPEC.md";')
    lines += [f'CM_ BU_ {node} "{text}";' for node, text in NODE_COMMENTS.items()]
    for fid, _, kind, _, _ in rows:
        lines.append(f'CM_ BO_ {fid} "{kind.comment}";')
        lines += [f'CM_ SG_ {fid} {s.name} "{s.comment}";' for s in kind.signals]
    lines += [
        'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;',
        'BA_DEF_ "ProtocolVersion" INT 0 255;',
        'BA_DEF_DEF_ "GenMsgCycleTime" 0;',
        'BA_DEF_DEF_ "ProtocolVersion" 0;',
        f'BA_ "ProtocolVersion" {PROTOCOL_VERSION};',
    ]
    lines += [
        f'BA_ "GenMsgCycleTime" BO_ {fid} {kind.cycle_ms};' for fid, _, kind, _, _ in rows if kind.cycle_ms
    ]
    for fid, _, kind, _, _ in rows:
        for s in kind.signals:
            if s.table:
                pairs = " ".join(f'{v} "{t}"' for v, t in sorted(TABLES[s.table].items()))
                lines.append(f"VAL_ {fid} {s.name} {pairs} ;")
    lines += [
        f"SIG_VALTYPE_ {fid} {s.name} : 1;" for fid, _, kind, _, _ in rows for s in kind.signals if s.is_float
    ]
    return "\n".join(lines) + "\n"


def frame_table() -> str:
    """Markdown table of the frame kinds, for SPEC.md: id, DLC, sender, period, protection."""
    lines = [
        "| kind (`codec.encode`) | id | DLC | sender | period | E2E | purpose |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in sorted(KINDS, key=lambda k: k.base_id + (1 if k.per_node else 0)):
        ident = f"0x{k.base_id:03X}" + ("+n" if k.per_node else "")
        sender = ("HOST" if k.from_host else "LINKn") + (
            " -> LINKn" if k.from_host and k.per_node else " -> all" if k.from_host else " -> HOST"
        )
        period = f"{k.cycle_ms} ms" if k.cycle_ms else "event"
        protected = "CRC + alive" if any(s.name == "CRC" for s in k.signals) else "none"
        lines.append(
            f"| `{k.name.lower()}` | {ident} | {k.dlc} | {sender} | {period} | {protected} | {k.comment} |"
        )
    return "\n".join(lines)


def signal_table() -> str:
    """Markdown table of every signal, for SPEC.md: bits, scale, range, unit, meaning."""
    lines = [
        "| frame | signal (`python`) | bits | scale | range | unit | meaning |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in sorted(KINDS, key=lambda k: k.base_id + (1 if k.per_node else 0)):
        for s in k.signals:
            lo, hi = s.limits()
            bits = f"{s.start}\\|{s.length}" + (" s" if s.signed else "") + (" float" if s.is_float else "")
            scale = "" if s.is_float else _num(s.scale)
            meaning = s.comment + (f" (`{s.table}`)" if s.table else "")
            lines.append(
                f"| {k.name} | {s.name} (`{snake(s.name)}`) | {bits} | {scale} | {_num(lo)}..{_num(hi)} "
                f"| {s.unit} | {meaning} |"
            )
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    """Write the DBC to argv[0] (default: stewart.dbc next to this module); with --spec, print
    the frame and signal tables of SPEC.md instead."""
    if argv[:1] == ["--spec"]:
        try:
            print(frame_table() + "\n\n" + signal_table(), flush=True)
        except BrokenPipeError:  # the reader went away (`| head`): no traceback at exit either
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    path = Path(argv[0]) if argv else Path(__file__).with_name("stewart.dbc")
    tmp = path.with_suffix(".tmp")
    tmp.write_text(render(), encoding="ascii")
    tmp.replace(path)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
