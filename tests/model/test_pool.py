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


@pytest.mark.parametrize("max_bytes", [3 << 20, 8 << 20])
def test_pooling_in_tiles_equals_the_whole_table(camera, dictionary, max_bytes):
    """pool_features in a small memory budget (tiles of a few thousand
    pixels) gives the FVs of one integral table over the whole frame, for
    rectangles of every size and place, saturation included."""
    p = CoreParams(fv_bits=6)                              # counts saturate at 63
    volume = extract_pfv(camera[:160, :200], dictionary, p)
    rng = np.random.default_rng(3)
    rects = np.concatenate([_random_rects(rng, volume.shape[:2], 300, 60),
                            [[0, 0, 159, 199], [150, 190, 159, 199], [0, 0, 0, 0]]])
    rects = rects[check_requests(rects, volume.shape[:2], p) == 0]
    whole = IntegralVolume(volume, p).features(rects)
    assert (whole == p.fv_max).any() and len(rects) > 250
    assert np.array_equal(pool_features(volume, rects, p, max_bytes=max_bytes), whole)


def test_a_request_too_large_for_the_budget_is_refused(camera, params, dictionary):
    volume = extract_pfv(camera[:64, :64], dictionary, params)
    with pytest.raises(ValueError, match="a request of 64 x 64 pixels needs"):
        pool_features(volume, [[0, 0, 63, 63]], params, max_bytes=100_000)
    with pytest.raises(ValueError, match="OUT_OF_FRAME"):
        pool_features(volume, [[0, 0, 64, 10]], params, max_bytes=100_000)


def test_the_model_core_pools_in_bounded_memory(dictionary, monkeypatch):
    """A frame whose whole integral table would take 120 MB (the old
    detect on a 1920 x 1080 photo: 4.45 GiB) is pooled within a few MB."""
    import tracemalloc
    from brfcore.driver import open_core
    from brfcore.model import QuantizedClassifier, pool
    monkeypatch.setattr(pool, "POOL_BYTES", 4 << 20)
    p = CoreParams(max_width=600, max_height=400, num_classes=2)
    frame = np.random.default_rng(0).integers(0, 256, (400, 600)).astype(np.uint8)
    rects = np.array([[r, c, r + 31, c + 31] for r in (0, 150, 368) for c in (0, 300, 568)])
    core = open_core("model", p)
    core.load_dictionary(dictionary)
    core.load_classifier(QuantizedClassifier(np.ones((2, p.feature_len), np.int64),
                                             np.zeros(2, np.int64), np.arange(2)))
    volume = extract_pfv(frame, dictionary, p)
    expected = IntegralVolume(volume, p).features(rects)
    core.process([frame[:8, :8]], [[[0, 0, 3, 3]]])         # the activation table, made once
    tracemalloc.start()
    try:
        [result] = core.process([frame], [rects])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.array_equal(result.fvs, expected)
    assert result.likelihoods[:, 0].tolist() == expected.sum(axis=1).tolist()
    assert peak < 30 << 20, f"{peak / 2 ** 20:.0f} MiB"
