"""Stereo image pairs from two file globs, read as grey images of one size."""

from __future__ import annotations

import glob

import cv2
import numpy as np

from stewart_common.errors import InputError


def image_pairs(left_glob: str, right_glob: str) -> list[tuple[str, str]]:
    """Sorted matches of both globs, paired in order; InputError when they do not pair up."""
    left, right = sorted(glob.glob(left_glob)), sorted(glob.glob(right_glob))
    for option, pattern, found in (("--left", left_glob, left), ("--right", right_glob, right)):
        if not found:
            raise InputError(f"{option}: no files match {pattern!r}")
    if len(left) != len(right):
        raise InputError(
            f"--left/--right: {len(left)} left images but {len(right)} right images; they must pair up"
        )
    return list(zip(left, right))


def read_grey(path: str, size: tuple[int, int] | None) -> np.ndarray:
    """A grey uint8 image; InputError when unreadable or not `size` (width, height) px."""
    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise InputError(f"{path}: cannot read as an image")
    if size is not None and (image.shape[1], image.shape[0]) != tuple(size):
        raise InputError(
            f"{path}: image is {image.shape[1]}x{image.shape[0]} px, expected {size[0]}x{size[1]}"
        )
    return image
