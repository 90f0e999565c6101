"""Integral vectors on a cell grid (docs/spec.md section 5, "Integral pooling").

The band is cut into cells of c x c pixels (c = params.iv_cell), cell (g, x)
covering rows c*g .. c*g + c - 1 and columns c*x .. c*x + c - 1. Within each
cell row g the integral vector runs along the row:

    H[g, x] = sum over x' < x of cell(g, x')      (mod 2^S, S = params.iv_bits)
    cell(g, x)[k] = the count of PFV bit k over the cell

so that a strip of a cell row, cells xa .. xb - 1, sums to
(H[g, xb] - H[g, xa]) mod 2^S, exact because a quadrant's strip holds at
most max_quadrant * c < 2^S counts. A request is *on the grid* when all its
quadrant bounds (r0, rm, r1 + 1 and c0, cm, c1 + 1) are multiples of c: its
quadrant q is the sum over its cell rows of one such difference, two corner
reads a cell row, then the saturation of section 5. Every other request is
summed pixel by pixel (the summer); both give the FVs of model.pool.

This module is the bit-exact reference of hdl.integral (what it stores, what
it reads) and its analytic cycle model; model.pool stays the specification of
the FVs themselves.
"""

import numpy as np

from .extract import unpack_pfv
from .pool import _as_rects, check_requests, quadrants
from .store import IV_LATENCY, cell_aligned, request_cycles

__all__ = ["on_grid", "cell_row_integrals", "integral_features", "query_cycles",
           "queries_cycles", "formation_cycles", "storage_bits"]


def on_grid(rects, params, frame_shape=None):
    """(N,) bool: the good requests (section 5's code OK against `frame_shape`,
    default the largest frame) whose quadrant bounds are all on the cell grid."""
    rects = _as_rects(rects)
    shape = (params.max_height, params.max_width) if frame_shape is None else frame_shape
    return (check_requests(rects, shape, params) == 0) & cell_aligned(rects, params)


def cell_row_integrals(volume, params):
    """(G, X // c + 1, K) int64: H[g, x] mod 2^S for the complete cell rows
    (G = H // c) of a PFV volume (H, X, bytes); H[g, 0] = 0."""
    c = params.iv_cell
    bits = unpack_pfv(volume, params.num_fields).astype(np.int64)
    rows, cols = bits.shape[0] // c, bits.shape[1] // c
    cells = bits[:rows * c, :cols * c].reshape(rows, c, cols, c, -1).sum(axis=(1, 3))
    table = np.zeros((rows, cols + 1, params.num_fields), np.int64)
    np.cumsum(cells, axis=1, out=table[:, 1:])
    return table & ((1 << params.iv_bits) - 1)


def integral_features(volume, rects, params):
    """(N, 4K) int64 FVs of on-grid requests from corner reads of H, mod 2^S
    as the hardware does; raises ValueError for a request that is not."""
    rects = _as_rects(rects)
    grid = on_grid(rects, params, volume.shape[:2])
    if not grid.all():
        bad = int(np.flatnonzero(~grid)[0])
        raise ValueError(f"rectangle {bad} {rects[bad].tolist()} is not a good request on "
                         f"the {params.iv_cell}-pixel cell grid")
    table, c, mask = cell_row_integrals(volume, params), params.iv_cell, (1 << params.iv_bits) - 1
    fvs = np.zeros((len(rects), 4, params.num_fields), np.int64)
    for n, bounds in enumerate(quadrants(rects) // c):
        for q, (ga, gb, xa, xb) in enumerate(bounds):
            strips = (table[ga:gb, xb] - table[ga:gb, xa]) & mask
            fvs[n, q] = strips.sum(axis=0)
    return np.minimum(fvs, params.fv_max).reshape(len(rects), -1)


def query_cycles(rect, params):
    """Cycles of an on-grid request in the calculator, from its acceptance to
    its result (docs/spec.md section 9): two corner reads per cell row of each
    quadrant, and 7 (the request's register, the address register, the read,
    the word's register, the strip, the summer's counts register and
    accumulators)."""
    c = params.iv_cell
    return IV_LATENCY + sum(2 * ((rb - ra) // c) for ra, rb, _, _ in quadrants([rect])[0])


def queries_cycles(rects, params):
    """(N,) int64: query_cycles of each on-grid rectangle, in one pass."""
    ra, rb = np.moveaxis(quadrants(np.asarray(rects, np.int64).reshape(-1, 4)), 2, 0)[:2]
    return IV_LATENCY + 2 * ((rb - ra) // params.iv_cell).sum(1)


def formation_cycles(width, params):
    """Cycles of the summer to form one cell row of a frame `width` pixels
    wide: a c x 2c rectangle a pair of cells (its four quadrants the cells'
    halves), and one more for a last odd cell (with its left neighbour)."""
    c = params.iv_cell
    cells = width // c
    return -(-cells // 2) * request_cycles([0, 0, c - 1, 2 * c - 1], params) if cells > 1 else 0


def storage_bits(params):
    """Bits of the calculator's RAM: a ring of iv_rows cell rows of iv_cols
    integral vectors of K * S bits (H[g, 0] = 0 is not stored)."""
    return params.iv_rows * params.iv_cols * params.num_fields * params.iv_bits
