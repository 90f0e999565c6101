import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.model import extract_pfv, pool_features
from brfcore.model.extract import pack_pfv
from brfcore.model.integral import (cell_row_integrals, formation_cycles, integral_features,
                                    on_grid, query_cycles, queries_cycles, storage_bits)
from brfcore.model.store import request_cycles, requests_cycles


def _grid_rects(rng, shape, n, cell, max_quadrant):
    """Random good requests with every quadrant bound on the cell grid."""
    rects = []
    while len(rects) < n:
        m, k = (int(rng.integers(1, max_quadrant // cell + 1)) * 2 * cell for _ in range(2))
        if m > shape[0] or k > shape[1]:
            continue
        r0 = int(rng.integers(0, (shape[0] - m) // cell + 1)) * cell
        c0 = int(rng.integers(0, (shape[1] - k) // cell + 1)) * cell
        rects.append([r0, c0, r0 + m - 1, c0 + k - 1])
    return np.array(rects, np.int64)


def test_corner_reads_equal_the_pooled_fvs(camera, params, dictionary):
    frame = camera[40:200, 100:300]                     # not a multiple of the cell
    volume = extract_pfv(frame, dictionary, params)
    rects = _grid_rects(np.random.default_rng(3), frame.shape, 60, params.iv_cell,
                        params.max_quadrant)
    rects = np.concatenate([rects, [[0, 0, 63, 63], [96, 136, 159, 199], [8, 8, 23, 23]]])
    assert on_grid(rects, params, frame.shape).all()
    assert integral_features(volume, rects, params).tolist() == \
        pool_features(volume, rects, params).tolist()


def test_entries_wrap_and_differences_stay_exact():
    p = CoreParams(num_fields=3, max_width=256, max_height=32, max_quadrant=8, iv_cell=4)
    assert p.iv_bits == 6                               # a strip holds at most 8 * 4 = 32
    rng = np.random.default_rng(0)
    bits = rng.random((32, 256, 3)) < 0.9
    volume = pack_pfv(bits)
    table = cell_row_integrals(volume, p)
    assert table.shape == (8, 65, 3) and table.max() < 64
    exact = bits.reshape(8, 4, 64, 4, 3).sum(axis=(1, 3)).cumsum(axis=1)
    assert exact.max() > 64                             # the entries did wrap
    assert (table[:, 1:] == exact % 64).all()
    rects = _grid_rects(rng, (32, 256), 80, 4, 8)
    assert integral_features(volume, rects, p).tolist() == pool_features(volume, rects, p).tolist()


def test_saturation_after_the_sum():
    p = CoreParams(num_fields=8, max_quadrant=16, fv_bits=7, iv_cell=8)
    volume = np.full((32, 32, 1), 0xFF, np.uint8)
    fv = integral_features(volume, [[0, 0, 31, 31], [0, 0, 15, 15]], p)
    assert fv[0].tolist() == [127] * 32                 # 256 per quadrant saturates
    assert fv[1].tolist() == [64] * 32


def test_what_is_on_the_grid():
    p = CoreParams(max_quadrant=32, iv_cell=8)
    rects = [[0, 0, 63, 63], [8, 16, 23, 47], [4, 4, 67, 67], [0, 0, 63, 55], [0, 0, 31, 39],
             [0, 0, 7, 7], [0, 0, 79, 79], [504, 0, 519, 15], [16, 8, 8, 23]]
    # 0..55 splits at 28; 0..39 at 20; 0..7 at 4 (an 8 x 8 request is off the grid);
    # too large, out of frame and inverted requests are not good
    assert on_grid(rects, p).tolist() == [True, True, False, False, False, False, False,
                                          False, False]


def test_cycle_models():
    p = CoreParams()
    # 64 x 64: four quadrants of four cell rows, two reads each
    assert query_cycles([0, 0, 63, 63], p) == 7 + 4 * 2 * 4
    assert query_cycles([0, 0, 15, 15], p) == 7 + 4 * 2 * 1
    # 640 pixels: 40 pairs of 8 x 16 (4-row quadrants of 8 or 8 + 8 pixels)
    assert formation_cycles(640, p) == 40 * request_cycles([0, 0, 7, 15], p)
    assert formation_cycles(632, p) == 40 * request_cycles([0, 0, 7, 15], p)   # 79 cells
    assert formation_cycles(15, p) == 0                 # no request on the grid fits


def test_cycle_models_of_many_requests_equal_one_by_one():
    """The vectorised models (for benchmarks of 10^5 requests) are the scalar ones."""
    p = CoreParams(sum_lanes=4)
    rng = np.random.default_rng(5)
    rects = rng.integers(-4, 90, (400, 4))
    rects[:, 2:] = rects[:, :2] + rng.integers(-3, 70, (400, 2))    # inverted, too large too
    got = requests_cycles(rects, p, (80, 100))
    assert got.tolist() == [request_cycles(r, p, (80, 100)) for r in rects]
    assert len(set(got.tolist())) > 20 and requests_cycles([], p).shape == (0,)
    grid = np.array([[g * 8, x * 8, g * 8 + 16 * m - 1, x * 8 + 16 * n - 1]
                     for g, x, m, n in rng.integers(0, 5, (50, 4)) + [0, 0, 1, 1]])
    assert queries_cycles(grid, p).tolist() == [query_cycles(r, p) for r in grid]


def test_storage_fits_the_papers_budget():
    p = CoreParams()
    assert (p.iv_rows, p.iv_cols, p.iv_bits) == (8, 80, 9)
    assert storage_bits(p) == 8 * 80 * 100 * 9 == 576_000
    # band (200 M20K by bits) + the ring: within TABLE 1's 250 M20K
    assert p.band_words * p.num_fields + storage_bits(p) <= 250 * 20480


def test_off_grid_requests_refused():
    p = CoreParams(num_fields=8)
    with pytest.raises(ValueError, match=r"rectangle 0 \[4, 4, 67, 67\] is not a good request"):
        integral_features(np.zeros((100, 100, 1), np.uint8), [[4, 4, 67, 67]], p)


@pytest.mark.parametrize("kw, message", [
    ({"iv_cell": 12}, r"iv_cell = 12 is not a power of two: allowed 2, 4, 8, 16, 32, 64"),
    ({"iv_cell": 1}, r"iv_cell = 1 is out of range: allowed 2..64"),
    ({"iv_cell": 128}, r"iv_cell = 128 is out of range"),
])
def test_bad_cells_rejected(kw, message):
    with pytest.raises(ValueError, match=message):
        CoreParams(**kw)
