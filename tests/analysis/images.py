"""Reading the PNGs the analysis writes, to tell a picture from a blank or broken one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.image import imread

#: Standard deviation of the grey levels (0-1) below which a panel counts as blank; a white panel
#: with one title line has ~0.03, a panel of grains > 0.2.
BLANK_STD = 0.08


def read_png(path: Path) -> np.ndarray:
    """RGB pixels (rows, columns, 3) in [0, 1]."""
    assert path.is_file(), f"{path} was not written"
    return imread(path)[..., :3]


def panels(image: np.ndarray, rows: int, skip_top: int = 0) -> list[np.ndarray]:
    """The image cut into `rows` equal horizontal strips, each without its top `skip_top` pixel rows."""
    height = image.shape[0] // rows
    return [image[i * height + skip_top : (i + 1) * height] for i in range(rows)]


def is_blank(image: np.ndarray) -> bool:
    return float(image.mean(axis=2).std()) < BLANK_STD


def count(image: np.ndarray, rgb: tuple[float, float, float], tolerance: float = 0.08) -> int:
    """Pixels within `tolerance` of colour `rgb` in every channel."""
    return int(np.all(np.abs(image - np.asarray(rgb)) <= tolerance, axis=2).sum())
