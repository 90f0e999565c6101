"""Quadrant pooling of the PFV volume into 4K feature vectors (docs/spec.md section 5).

A request is a rectangle (r0, c0, r1, c1), both corners inclusive. Its M rows
split at rm = r0 + M//2 and its N columns at cm = c0 + N//2; the quadrants are
top-left, top-right, bottom-left, bottom-right, and FV[q*K + k] is the count of
PFV bit k over quadrant q, saturated at 2^fv_bits - 1.
"""

import numpy as np

from ..spec import RequestError
from .extract import unpack_pfv

__all__ = ["RequestError", "check_requests", "fits_request_fields", "IntegralVolume",
           "pool_features", "POOL_BYTES", "quadrants", "sliding_windows"]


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


def _check_volume(volume, params):
    volume = np.asarray(volume)
    nbytes = (params.num_fields + 7) // 8
    if volume.dtype != np.uint8 or volume.ndim != 3 or volume.shape[2] != nbytes:
        raise ValueError(f"a PFV volume is (H, X, {nbytes}) uint8, not "
                         f"{volume.shape} {volume.dtype}")
    return volume


def _refuse_bad(rects, shape, params):
    """ValueError naming the first rectangle with an error, if any."""
    errors = check_requests(rects, shape, params)
    if errors.any():
        bad = int(np.flatnonzero(errors)[0])
        raise ValueError(f"rectangle {bad} {rects[bad].tolist()} is invalid: "
                         f"{RequestError(errors[bad]).name} (frame {tuple(shape)}, "
                         f"max_quadrant {params.max_quadrant})")


class IntegralVolume:
    """Integral images of the K feature maps: a quadrant sum costs four reads."""

    def __init__(self, volume, params):
        volume = _check_volume(volume, params)
        self.params = params
        self.shape = volume.shape[:2]
        bits = unpack_pfv(volume, params.num_fields)
        self.table = np.zeros((self.shape[0] + 1, self.shape[1] + 1, params.num_fields), np.int32)
        np.cumsum(bits, axis=0, dtype=np.int32, out=self.table[1:, 1:])
        np.cumsum(self.table[1:, 1:], axis=1, dtype=np.int32, out=self.table[1:, 1:])

    def features(self, rects):
        """(N, 4K) int64 feature vectors; raises ValueError on any bad rectangle."""
        rects = _as_rects(rects)
        _refuse_bad(rects, self.shape, self.params)
        q = quadrants(rects)
        ra, rb, ca, cb = (q[..., i] for i in range(4))
        t = self.table
        sums = (t[rb, cb].astype(np.int64) - t[ra, cb] - t[rb, ca] + t[ra, ca])
        return np.minimum(sums, self.params.fv_max).reshape(len(rects), -1)


# the integral tables pool_features builds at a time, at most (bytes)
POOL_BYTES = 64 << 20


def _integral_bytes(rows, cols, params):
    """Bytes IntegralVolume takes for a rows x cols volume: the unpacked bits
    (bool) and the (rows + 1) x (cols + 1) x K int32 table."""
    k = params.num_fields
    return rows * cols * k + (rows + 1) * (cols + 1) * k * 4


def pool_features(volume, rects, params, *, max_bytes=None):
    """FVs of a list of rectangles over one PFV volume: IntegralVolume's,
    in bounded memory. A volume whose integral table exceeds `max_bytes` is
    pooled in tiles: the requests grouped by the T x T cell of their top-left
    corner, each group summed over an integral table of the part of the
    volume it covers (T chosen so that a cell and the largest request fit in
    `max_bytes`, default POOL_BYTES). The sums are exact, so the FVs are
    those of the whole table; ValueError for a bad rectangle, or one too
    large for `max_bytes`."""
    max_bytes = POOL_BYTES if max_bytes is None else max_bytes
    rects = _as_rects(rects)
    volume = _check_volume(volume, params)
    shape = volume.shape[:2]
    _refuse_bad(rects, shape, params)
    if len(rects) == 0:
        return np.zeros((0, params.feature_len), np.int64)
    if _integral_bytes(*shape, params) <= max_bytes:
        return IntegralVolume(volume, params).features(rects)
    side = int(max((rects[:, 2] - rects[:, 0]).max(), (rects[:, 3] - rects[:, 1]).max())) + 1
    per_pixel = 5 * params.num_fields                  # the bits and the table, per pixel
    cell = int(np.sqrt(max_bytes / per_pixel)) - side - 1
    if cell < 1:
        raise ValueError(f"a request of {side} x {side} pixels needs an integral table of "
                         f"{_integral_bytes(side, side, params) / 2 ** 20:.0f} MiB: above "
                         f"max_bytes = {max_bytes / 2 ** 20:.0f} MiB")
    keys = (rects[:, 0] // cell) * (shape[1] // cell + 1) + rects[:, 1] // cell
    order = np.argsort(keys, kind="stable")
    bounds = np.flatnonzero(np.diff(keys[order])) + 1
    out = np.empty((len(rects), params.feature_len), np.int64)
    for group in np.split(order, bounds):
        part = rects[group]
        r0, c0 = part[:, 0].min(), part[:, 1].min()
        r1, c1 = part[:, 2].max() + 1, part[:, 3].max() + 1
        tile = IntegralVolume(volume[r0:r1, c0:c1], params)
        out[group] = tile.features(part - np.array([r0, c0, r0, c0]))
    return out


def sliding_windows(shape, window, step):
    """(N, 4) inclusive corners of window x window boxes every `step` pixels
    (both integers >= 1)."""
    for name, value in (("window", window), ("step", step)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} = {value!r} is out of range: allowed an integer >= 1")
    h, w = shape
    rows = np.arange(0, h - window + 1, step)
    cols = np.arange(0, w - window + 1, step)
    r, c = np.meshgrid(rows, cols, indexing="ij")
    r, c = r.reshape(-1), c.reshape(-1)
    return np.stack([r, c, r + window - 1, c + window - 1], 1).astype(np.int64).reshape(-1, 4)
