import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.model import IntegralVolume, RequestError, check_requests, extract_pfv, pool_features
from brfcore.model.extract import pack_pfv
from brfcore.model.reference import reference_fv


def _random_rects(rng, shape, n, max_side):
    r0 = rng.integers(0, shape[0], n)
    c0 = rng.integers(0, shape[1], n)
    r1 = np.minimum(shape[0] - 1, r0 + rng.integers(0, max_side, n))
    c1 = np.minimum(shape[1] - 1, c0 + rng.integers(0, max_side, n))
    return np.stack([r0, c0, r1, c1], 1)


def test_integral_pooling_equals_reference(camera, params, dictionary):
    frame = camera[100:180, 200:290]
    volume = extract_pfv(frame, dictionary, params)
    bits = np.unpackbits(volume, axis=-1, count=params.num_fields, bitorder="little")
    rng = np.random.default_rng(1)
    rects = np.concatenate([_random_rects(rng, frame.shape, 40, 64),
                            [[0, 0, 0, 0], [0, 0, 63, 63], [16, 26, 79, 89], [79, 89, 79, 89], [5, 5, 6, 9]]])
    fvs = pool_features(volume, rects, params)
    assert fvs.shape == (len(rects), 4 * params.num_fields)
    for rect, fv in zip(rects, fvs):
        assert fv.tolist() == reference_fv(bits, rect, params), rect


def test_odd_split_and_quadrant_order():
    p = CoreParams(num_fields=1, max_quadrant=4)
    bits = np.zeros((5, 5, 1), bool)
    bits[0:1, 0:1] = 1          # top-left quadrant of (0,0)-(2,2) is row 0, col 0 only
    bits[1:3, 1:3] = 1
    volume = pack_pfv(bits)
    fv = pool_features(volume, [[0, 0, 2, 2]], p)[0]
    # M = N = 3: top rows {0}, bottom {1,2}; left cols {0}, right {1,2}
    assert fv.tolist() == [1, 0, 0, 4]


def test_saturation_at_fv_bits():
    p = CoreParams(num_fields=8, fv_bits=4)
    volume = np.full((20, 20, 1), 0xFF, np.uint8)
    fv = pool_features(volume, [[0, 0, 19, 19], [0, 0, 5, 5]], p)
    assert fv[0].tolist() == [15] * 32                  # 100 per quadrant saturates at 15
    assert fv[1].tolist() == [9] * 32


def test_request_errors():
    p = CoreParams(max_quadrant=4)
    rects = [[0, 0, 7, 7], [0, 0, 8, 7], [3, 3, 2, 5], [0, 0, 10, 10], [-1, 0, 2, 2],
             [0, 0, 9, 0]]
    codes = check_requests(rects, (10, 10), p)
    assert codes.tolist() == [RequestError.OK, RequestError.TOO_LARGE, RequestError.INVERTED,
                              RequestError.OUT_OF_FRAME, RequestError.OUT_OF_FRAME,
                              RequestError.TOO_LARGE]
    volume = np.zeros((10, 10, 13), np.uint8)
    with pytest.raises(ValueError, match=r"rectangle 1 .* TOO_LARGE"):
        IntegralVolume(volume, p).features(rects[:2])


def test_bad_volume_and_rect_types(params):
    with pytest.raises(ValueError, match=r"a PFV volume is \(H, X, 13\) uint8"):
        IntegralVolume(np.zeros((4, 4, 12), np.uint8), params)
    with pytest.raises(TypeError, match="rectangles must be integers"):
        pool_features(np.zeros((4, 4, 13), np.uint8), [[0.0, 0, 1, 1]], params)
