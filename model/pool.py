"""Quadrant pooling of the PFV volume into 4K feature vectors (docs/spec.md section 5).

A request is a rectangle (r0, c0, r1, c1), both corners inclusive. Its M rows
split at rm = r0 + M//2 and its N columns at cm = c0 + N//2; the quadrants are
top-left, top-right, bottom-left, bottom-right, and FV[q*K + k] is the count of
PFV bit k over quadrant q, saturated at 2^fv_bits - 1.
"""

import numpy as np

from ..spec import RequestError
from .extract import unpack_pfv

__all__ = ["RequestError", "check_requests", "fits_request_fields", "IntegralVolume", "pool_features", "quadrants",
           "sliding_windows"]


def _as_rects(rects):
    rects = np.asarray(rects)
    if rects.dtype == bool or not np.issubdtype(rects.dtype, np.integer):
        raise TypeError(f"rectangles must be integers, not {rects.dtype}")
    rects = rects.astype(np.int64).reshape(-1, 4) if rects.size else np.zeros((0, 4), np.int64)
    return rects


def fits_request_fields(rects, params):
    """Which of the (N, 4) requests the request fields (row_bits, col_bits
    unsigned) can carry."""
    rects = np.asarray(rects, np.int64).reshape(-1, 4)
    rows, cols = rects[:, [0, 2]], rects[:, [1, 3]]
    return ((rows >= 0) & (rows < 1 << params.row_bits)).all(axis=1) & \
           ((cols >= 0) & (cols < 1 << params.col_bits)).all(axis=1)


def check_requests(rects, frame_shape, params):
    """The RequestError code of each rectangle, shape (N,)."""
    rects = _as_rects(rects)
    r0, c0, r1, c1 = rects.T
    height, width = frame_shape
    codes = np.full(len(rects), RequestError.OK, np.int64)
    big = ((r1 - r0 + 1) - (r1 - r0 + 1) // 2 > params.max_quadrant) | \
          ((c1 - c0 + 1) - (c1 - c0 + 1) // 2 > params.max_quadrant)
    codes[big] = RequestError.TOO_LARGE
    codes[(r1 < r0) | (c1 < c0)] = RequestError.INVERTED
    outside = (np.minimum(r0, r1) < 0) | (np.minimum(c0, c1) < 0) | \
              (np.maximum(r0, r1) >= height) | (np.maximum(c0, c1) >= width)
    codes[outside] = RequestError.OUT_OF_FRAME
    return codes


def quadrants(rects):
    """(N, 4, 4) half-open row/column bounds (ra, rb, ca, cb) of the four quadrants."""
    r0, c0, r1, c1 = _as_rects(rects).T
    rm, cm = r0 + (r1 - r0 + 1) // 2, c0 + (c1 - c0 + 1) // 2
    return np.stack([
        np.stack([r0, rm, c0, cm], -1), np.stack([r0, rm, cm, c1 + 1], -1),
        np.stack([rm, r1 + 1, c0, cm], -1), np.stack([rm, r1 + 1, cm, c1 + 1], -1),
    ], axis=1)


class IntegralVolume:
    """Integral images of the K feature maps: a quadrant sum costs four reads."""

    def __init__(self, volume, params):
        volume = np.asarray(volume)
        nbytes = (params.num_fields + 7) // 8
        if volume.dtype != np.uint8 or volume.ndim != 3 or volume.shape[2] != nbytes:
            raise ValueError(f"a PFV volume is (H, X, {nbytes}) uint8, not "
                             f"{volume.shape} {volume.dtype}")
        self.params = params
        self.shape = volume.shape[:2]
        bits = unpack_pfv(volume, params.num_fields)
        self.table = np.zeros((self.shape[0] + 1, self.shape[1] + 1, params.num_fields), np.int32)
        np.cumsum(bits, axis=0, dtype=np.int32, out=self.table[1:, 1:])
        np.cumsum(self.table[1:, 1:], axis=1, dtype=np.int32, out=self.table[1:, 1:])

    def features(self, rects):
        """(N, 4K) int64 feature vectors; raises ValueError on any bad rectangle."""
        rects = _as_rects(rects)
        errors = check_requests(rects, self.shape, self.params)
        if errors.any():
            bad = int(np.flatnonzero(errors)[0])
            raise ValueError(f"rectangle {bad} {rects[bad].tolist()} is invalid: "
                             f"{RequestError(errors[bad]).name} (frame {self.shape}, "
                             f"max_quadrant {self.params.max_quadrant})")
        q = quadrants(rects)
        ra, rb, ca, cb = (q[..., i] for i in range(4))
        t = self.table
        sums = (t[rb, cb].astype(np.int64) - t[ra, cb] - t[rb, ca] + t[ra, ca])
        return np.minimum(sums, self.params.fv_max).reshape(len(rects), -1)


def pool_features(volume, rects, params):
    """FVs of a list of rectangles over one PFV volume."""
    return IntegralVolume(volume, params).features(rects)


def sliding_windows(shape, window, step):
    """(N, 4) inclusive corners of window x window boxes every `step` pixels."""
    h, w = shape
    rows = np.arange(0, h - window + 1, step)
    cols = np.arange(0, w - window + 1, step)
    r, c = np.meshgrid(rows, cols, indexing="ij")
    r, c = r.reshape(-1), c.reshape(-1)
    return np.stack([r, c, r + window - 1, c + window - 1], 1).astype(np.int64).reshape(-1, 4)
