"""The input image as grey levels: conversion of grey / BGR / BGRA uint8 arrays, and the
sensor-noise level that sets the edge detector's thresholds.

>>> import numpy as np
>>> to_gray(np.full((2, 3, 3), 200, np.uint8)).shape
(2, 3)
>>> noise_sigma(np.full((8, 8), 100, np.uint8))
0.0
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["to_gray", "noise_sigma", "sample", "reduced"]


def to_gray(image: np.ndarray) -> np.ndarray:
    """A contiguous grey ``(H, W)`` uint8 copy or view of a grey, BGR or BGRA uint8 image."""
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"extract: expected a uint8 image, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim == 2:
        return np.ascontiguousarray(a)
    if a.ndim == 3 and a.shape[2] == 3:
        return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_BGR2GRAY)
    if a.ndim == 3 and a.shape[2] == 4:
        return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_BGRA2GRAY)
    raise ValueError(f"extract: expected a grey (H, W) or BGR (H, W, 3) image, got shape {a.shape}")


def noise_sigma(gray: np.ndarray) -> float:
    """Robust sensor-noise estimate (grey levels) from horizontal pixel differences: the
    median absolute difference ignores the few differences that straddle an edge.

    Every 4th row; the median comes from the histogram of the 256 possible differences
    (exactly ``np.median`` of them, ~10x faster than sorting half a million values)."""
    rows = np.asarray(gray)[::4]
    if rows.dtype != np.uint8 or rows.ndim != 2 or rows.shape[1] < 2:
        d = np.abs(np.diff(rows.astype(np.int16), axis=1))
        return float(1.4826 * np.median(d) / np.sqrt(2.0))
    d = cv2.absdiff(rows[:, 1:], rows[:, :-1])
    cum = np.cumsum(np.bincount(d.ravel(), minlength=256))
    n = int(cum[-1])
    k = n // 2
    at = lambda r: int(np.searchsorted(cum, r, side="right"))  # noqa: E731 - value of rank r
    med = float(at(k)) if n % 2 else 0.5 * (at(k - 1) + at(k))
    return float(1.4826 * med / np.sqrt(2.0))


def sample(gray_f: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """The grey levels of the float32 image ``gray_f`` at the points ``pts`` ``(n, 2)`` (x, y
    px), bilinear, the border replicated beyond the image.

    >>> sample(np.array([[0.0, 10.0], [20.0, 30.0]], np.float32), np.array([[0.5, 0.5], [5.0, 0.0]])).tolist()
    [15.0, 10.0]
    """
    xy = np.asarray(pts, dtype=np.float32).reshape(1, -1, 2)
    return cv2.remap(gray_f, xy[..., 0], xy[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()


def reduced(img: np.ndarray, max_px: int | None) -> tuple[np.ndarray, int]:
    """``img`` ``k`` times smaller and ``k``, the least integer that brings its longer side
    within ``max_px`` (1 and ``img`` itself when it is within, or ``max_px`` is None): the mean
    of k x k blocks exactly (the last < k rows / columns left out), so that reduced pixel i
    covers pixels k i .. k i + k - 1 (centre k i + (k - 1) / 2).

    >>> small, k = reduced(np.arange(36, dtype=np.float32).reshape(6, 6), 3)
    >>> k, small.tolist()
    (2, [[3.5, 5.5, 7.5], [15.5, 17.5, 19.5], [27.5, 29.5, 31.5]])
    """
    h, w = img.shape[:2]
    k = max(1, int(np.ceil(max(h, w) / max_px))) if max_px else 1
    if k == 1:
        return img, 1
    return cv2.resize(img[: h // k * k, : w // k * k], (w // k, h // k), interpolation=cv2.INTER_AREA), k
