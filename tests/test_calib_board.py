"""`stewart-calib board`: the printable image, and one line for an image it cannot write."""

from __future__ import annotations

import cv2
import pytest

from calibration.cli import main


def test_the_board_image_is_written_at_the_printer_resolution(tmp_path, capsys):
    out = tmp_path / "board.png"
    assert main(["board", "--board", "9x6", "--square", "0.03", "--dpi", "100", "--out", str(out)]) == 0
    image = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (7 * 118 + 2 * 118, 10 * 118 + 2 * 118)  # 118 px squares, one square of margin
    # 118 px at 100 dpi print 29.972 mm, not the 30 mm asked for: the line says what is printed
    assert "squares 29.972 mm (118 px), pattern 299.7 x 209.8 mm" in capsys.readouterr().out
    assert not [p for p in tmp_path.iterdir() if p.name != "board.png"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", "{tmp}"], "--out: {tmp}: is a directory"),
        (["--out", "{tmp}/b.txt"], "--out: {tmp}/b.txt: not an image file name OpenCV can write"),
        (["--out", "/proc/x/b.png"], "--out: /proc/x/b.png: folder /proc/x does not exist"),
        (["--dpi", "1e9"], "--square 0.03 m at --dpi 1e+09: the image would be"),
        (["--dpi", "inf"], "--dpi: must be > 0 and finite"),
        (["--square", "100"], "--square 100 m at --dpi 300: the image would be"),
        (
            ["--square", "0.0005", "--dpi", "100"],
            "--square 0.0005 m at --dpi 100: 2 px a square, need at least 8",
        ),
    ],
)
def test_an_image_that_cannot_be_written_is_one_line(tmp_path, capsys, args, message):
    options = {"--board": "9x6", "--square": "0.03", "--out": str(tmp_path / "b.png")}
    options.update({key: value.format(tmp=tmp_path) for key, value in zip(args[::2], args[1::2])})
    assert main(["board", *[item for pair in options.items() for item in pair]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.format(tmp=tmp_path) in err, err
    assert not list(tmp_path.iterdir())
