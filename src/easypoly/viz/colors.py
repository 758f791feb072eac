"""Stable track colours: a track id gets the same colour in every frame, picture and run."""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np

#: Hue step between consecutive integer ids (the golden ratio spreads any run of ids evenly).
GOLDEN = 0.6180339887498949

#: Outcome colours of the error views (RGB).
ERROR_COLORS: dict[str, tuple[float, float, float]] = {
    "tp": (0.20, 0.63, 0.17),  # matched result
    "fp": (0.89, 0.10, 0.11),  # false positive
    "fn": (1.00, 0.50, 0.00),  # missed ground truth
    "ids": (0.60, 0.10, 0.75),  # identity switch
    "gt": (0.55, 0.55, 0.55),  # matched ground truth
}


def id_number(track_id: object) -> int:
    """An integer for a track id: the id itself when it is an integer (or spells one, as the
    tracker's ids do), else the CRC-32 of its text (nuScenes instance tokens)."""
    if isinstance(track_id, int | np.integer):
        return int(track_id)
    text = str(track_id)
    if text.isdigit():
        return int(text)
    return zlib.crc32(text.encode())


def hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3) RGB in [0, 1] of hues, saturations and values in [0, 1]."""
    h = np.asarray(h, dtype=np.float64) % 1.0
    i = np.floor(h * 6.0).astype(np.int64) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    table = np.stack([
        np.stack([v, t, p], -1), np.stack([q, v, p], -1), np.stack([p, v, t], -1),
        np.stack([p, q, v], -1), np.stack([t, p, v], -1), np.stack([v, p, q], -1),
    ])  # fmt: skip
    return table[i, np.arange(len(h))]


def track_colors(ids: Sequence[object] | np.ndarray) -> np.ndarray:
    """(N, 3) RGB colours of track ids: the hue advances by the golden ratio from id to id, so
    distinct ids get distinct colours and the tracks of a frame well-separated hues; saturation
    and value take one of three levels each, from the id, for more contrast."""
    n = np.array([id_number(i) for i in ids], dtype=np.float64)
    hue = (n * GOLDEN) % 1.0
    sat = 0.95 - 0.15 * (n % 3)
    val = 0.85 - 0.12 * ((n // 3) % 3)
    return hsv_to_rgb(hue, sat, val)
