"""`stewart-calib board`: the printable image, the resolution it records, the default that
prints on A4 and Letter, and one line for an image it cannot write."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from calibration.cli import main
from calibration.commands.board import PAPERS, PRINTER_MARGIN, paper_fit
from host.vision.sources import png_with_resolution

INCH = 0.0254


def _printed(path) -> tuple[np.ndarray, float]:
    """The image as a PNG reader other than OpenCV sees it, and its recorded dots per inch."""
    with Image.open(path) as image:
        dpi_x, dpi_y = image.info["dpi"]
        assert dpi_x == pytest.approx(dpi_y)
        return np.asarray(image), dpi_x


def test_the_board_image_is_written_at_the_printer_resolution(tmp_path, capsys):
    out = tmp_path / "board.png"
    assert main(["board", "--board", "9x6", "--square", "0.03", "--dpi", "100", "--out", str(out)]) == 0
    image = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (7 * 118 + 2 * 118, 10 * 118 + 2 * 118)  # 118 px squares, one square of margin
    pixels, dpi = _printed(out)
    assert (pixels == image).all()
    assert 118 / dpi * INCH == pytest.approx(0.03, rel=1e-4)  # a square prints at --square
    assert not [p for p in tmp_path.iterdir() if p.name != "board.png"]
    # 118 px recorded at 3933 px/m (99.9 dpi) print 30.003 mm: the line says what is printed
    line = capsys.readouterr().out
    assert "at 99.9 dpi (recorded in the PNG); print at 100 %" in line
    assert "squares 30.003 mm (118 px), pattern 300.0 x 210.0 mm" in line


def test_the_default_board_prints_on_a4_and_letter_without_scaling(tmp_path, capsys):
    out = tmp_path / "board.png"
    assert main(["board", "--out", str(out)]) == 0
    pixels, dpi = _printed(out)
    height, width = (side / dpi * INCH for side in pixels.shape)
    for paper_width, paper_height in PAPERS.values():  # landscape, inside the printer's margins
        assert width <= paper_height - 2 * PRINTER_MARGIN and height <= paper_width - 2 * PRINTER_MARGIN
    assert width == pytest.approx(12 * 0.020, rel=1e-4)  # 10 squares and a square of margin each side
    assert "fits A4 (landscape) and Letter (landscape)" in capsys.readouterr().out


def test_paper_fit_names_the_orientation_only_when_one_is_needed():
    assert paper_fit(0.18, 0.135) == "fits A4 and Letter"
    assert paper_fit(0.24, 0.18) == "fits A4 (landscape) and Letter (landscape)"
    assert paper_fit(0.275, 0.19) == "fits A4 (landscape)"
    assert paper_fit(0.36, 0.27) == "larger than A4 and Letter"


@settings(max_examples=50, deadline=None)
@given(
    st.integers(1, 40), st.integers(1, 40), st.integers(1, 2**31 - 1), st.integers(1, 2**31 - 1), st.randoms()
)
def test_the_resolution_chunk_leaves_the_pixels_and_replaces_any_earlier_one(
    rows, columns, first, second, random
):
    image = np.array([[random.randrange(256) for _ in range(columns)] for _ in range(rows)], np.uint8)
    png = cv2.imencode(".png", image)[1].tobytes()
    written = png_with_resolution(png_with_resolution(png, first), second)
    assert written.count(b"pHYs") == 1
    with Image.open(io.BytesIO(written)) as read:
        assert read.info["dpi"][0] == pytest.approx(second * INCH)
        assert (np.asarray(read) == image).all()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", "{tmp}"], "--out: {tmp}: is a directory"),
        (["--out", "{tmp}/b.txt"], "--out: {tmp}/b.txt: the board is written as PNG"),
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
