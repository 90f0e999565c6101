"""The fast extraction paths against the plain per-pixel reference of spec.md."""

import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.model import extract_pfv, extract_pfv_packed, unpack_pfv
from brfcore.model.binarize import patch_codes
from brfcore.model.extract import activation_levels, isqrt_array
from brfcore.model.reference import reference_pfv

from helpers import learned_dictionary, random_dictionary

SWEEP = [  # (W, K, m, F)
    (4, 100, 0.5, 4), (4, 100, 0.0, 4), (4, 37, -0.75, 2), (2, 5, 1.0, 0), (4, 50, 0.3125, 4),
    (3, 64, 0.25, 3), (5, 20, 0.5, 1), (6, 9, -1.5, 1), (8, 3, 2.0, 2), (4, 100, -3.875, 3),
]


def _frames(camera, rng, pixel_bits=8):
    real = camera[150:170, 240:266]
    noise = rng.integers(0, 1 << pixel_bits, (13, 11))
    flat = np.full((9, 9), 77)
    steps = np.kron(rng.integers(0, 2, (4, 4)), np.ones((3, 3), int)) * 200
    return [real, noise, flat, steps]


@pytest.mark.parametrize("w, k, m, f", SWEEP)
def test_fast_paths_equal_reference(w, k, m, f, camera):
    p = CoreParams(patch_size=w, num_fields=k, sparsity=m, sparsity_frac_bits=f)
    rng = np.random.default_rng(w * 1000 + k)
    dictionaries = [random_dictionary(p, k)]
    if k >= 8:
        dictionaries.append(learned_dictionary(p))
    for d in dictionaries:
        for frame in _frames(camera, rng):
            want = reference_pfv(frame, d, p)
            packed = unpack_pfv(extract_pfv_packed(frame, d, p), k)
            assert np.array_equal(packed, want), np.argwhere(packed != want)[:5]
            fast = unpack_pfv(extract_pfv(frame, d, p), k)
            assert np.array_equal(fast, want), np.argwhere(fast != want)[:5]


def test_lookup_equals_packed_on_a_whole_real_frame(camera, params, dictionary):
    assert np.array_equal(extract_pfv(camera, dictionary, params),
                          extract_pfv_packed(camera, dictionary, params))


def test_border_is_zero_and_interior_is_sparse(camera, params, dictionary):
    bits = unpack_pfv(extract_pfv(camera, dictionary, params), params.num_fields)
    a, w = params.patch_anchor, params.patch_size
    border = np.ones(camera.shape, bool)
    border[a:camera.shape[0] - w + 1 + a, a:camera.shape[1] - w + 1 + a] = False
    assert not bits[border].any()
    assert 0.1 < bits[~border].mean() < 0.5


def test_sixteen_bit_pixels(camera):
    p = CoreParams(pixel_bits=16, num_fields=12)
    d = random_dictionary(p, 3)
    frame = camera[:12, :14].astype(np.uint16) * 257
    assert np.array_equal(unpack_pfv(extract_pfv(frame, d, p), 12), reference_pfv(frame, d, p))


def test_codes_bit_order():
    p = CoreParams(patch_size=2)
    frame = np.array([[9, 0], [0, 0]])          # only the top-left pixel is above the mean
    assert patch_codes(frame, p).tolist() == [[0b0001]]
    frame = np.array([[0, 0], [0, 9]])          # bit t = i*W + j: bottom-right is bit 3
    assert patch_codes(frame, p).tolist() == [[0b1000]]
    assert patch_codes(np.full((2, 2), 5), p).tolist() == [[0b1111]]   # ties are 1


def test_isqrt_array_exact():
    n = np.concatenate([np.arange(5000), np.array([(1 << 52) - 1, (1 << 50), 10 ** 15])])
    r = isqrt_array(n)
    assert np.all(r * r <= n) and np.all((r + 1) * (r + 1) > n)
    with pytest.raises(ValueError):
        isqrt_array([-1])


def test_threshold_ties_do_not_activate():
    # m = 0: PFV_k = DV_k < mean, strictly. DV = (0, 2): mean 1, only DV=0 fires.
    p = CoreParams(num_fields=2, sparsity=0.0)
    at = activation_levels(np.array([2]), np.array([4]), p)
    assert at.tolist() == [1]
    at = activation_levels(np.array([4]), np.array([8]), p)   # DV = (2, 2): none below 2
    assert at.tolist() == [2]


@pytest.mark.parametrize("bad, error, match", [
    (np.zeros((10, 10), float), TypeError, "integer pixels"),
    (np.zeros((10, 10), bool), TypeError, "integer pixels"),
    (np.zeros((10, 10, 3), np.uint8), ValueError, "must be 2-D"),
    (np.zeros((3, 10), np.uint8), ValueError, "smaller than a 4x4 patch"),
    (np.full((8, 8), 256), ValueError, r"allowed 0..255"),
    (np.full((8, 8), -1), ValueError, r"out of range"),
])
def test_bad_frames_raise(bad, error, match, params, dictionary):
    with pytest.raises(error, match=match):
        extract_pfv(bad, dictionary, params)


def test_dictionary_must_match_params(camera, dictionary):
    from brfcore.model import DictionaryError
    with pytest.raises(DictionaryError, match="K = 100 but the parameters are W = 4, K = 50"):
        extract_pfv(camera, dictionary, CoreParams(num_fields=50))
    with pytest.raises(TypeError, match="must be a Dictionary"):
        extract_pfv(camera, [1, 2, 3], CoreParams())


@pytest.mark.parametrize("m, f", [(0.5, 4), (1.0, 0), (-0.5, 4), (0.75, 4), (-1.25, 2),
                                  (3.96875, 5), (-4.0, 3)])
def test_integer_rule_is_the_exact_real_rule(m, f):
    """Every distance vector, not only those of real images: random ones with
    many exact ties (few distinct distances), against exact rational arithmetic."""
    from brfcore.model.exactness import exact_rule
    from brfcore.model.extract import activate
    p = CoreParams(num_fields=25, sparsity=m, sparsity_frac_bits=f)
    rng = np.random.default_rng(int(f * 100 + m * 10) % 1000)
    dv = np.concatenate([rng.integers(0, 17, (4000, 25)),
                         rng.choice([0, 4, 8, 16], (4000, 25)),
                         np.full((1, 25), 7)])
    assert np.array_equal(activate(dv, p), exact_rule(dv, p))
