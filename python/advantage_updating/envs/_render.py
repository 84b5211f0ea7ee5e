"""The environments' ``rgb_array`` frames: one track per state coordinate."""

from __future__ import annotations

import numpy as np

_RENDER_SIZE = (64, 256)  # (height, width) of one track


def track(x: float, x_bound: float) -> np.ndarray:
    """A small rgb picture of state ``x`` on the track [-x_bound, x_bound]."""
    h, w = _RENDER_SIZE
    frame = np.full((h, w, 3), 255, dtype=np.uint8)
    frame[h // 2 - 1 : h // 2 + 1, :] = 160  # the track

    def column(x: float) -> int:
        return round((min(max(x / x_bound, -1.0), 1.0) + 1.0) / 2.0 * (w - 1))

    frame[h // 4 : 3 * h // 4, column(0.0)] = (0, 150, 0)  # the goal, x = 0
    c = column(x)
    frame[h // 2 - 6 : h // 2 + 6, max(0, c - 3) : c + 4] = (200, 30, 30)  # the state
    return frame


def tracks(x: np.ndarray, x_bound: float) -> np.ndarray:
    """One track per state coordinate, stacked."""
    return np.concatenate([track(float(v), x_bound) for v in x], axis=0)


def frame(x: float | np.ndarray, x_bound: float) -> np.ndarray:
    """The frame of a state: one track for the paper's scalar state, one per coordinate of
    an array."""
    if isinstance(x, np.ndarray):
        return tracks(x, x_bound)
    return track(x, x_bound)
