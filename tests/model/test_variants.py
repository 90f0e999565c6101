"""The float variants of Fig. 5 (model/variants.py) against plain per-pixel loops."""

from fractions import Fraction

import numpy as np
import pytest
import skimage.data

from brfcore.model.dictionary import Dictionary, DictionaryError
from brfcore.model.extract import extract_pfv
from brfcore.model.learn import learn_dictionary
from brfcore.model.pool import pool_features
from brfcore.model.variants import (RealFields, encode_binary1, encode_binary2, encode_real,
                                    learn_real_fields)
from brfcore.params import CoreParams


def random_images(n, h, w, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (n, h, w), dtype=np.uint8)


def random_dictionary(params, seed=1):
    rng = np.random.default_rng(seed)
    return Dictionary(params.patch_size,
                      rng.integers(0, 1 << params.patch_bits, params.num_fields, dtype=np.uint64))


def camera_crops(n, h, w, seed=2):
    cam = skimage.data.camera()
    rng = np.random.default_rng(seed)
    tops = rng.integers(0, cam.shape[0] - h, n)
    lefts = rng.integers(0, cam.shape[1] - w, n)
    return np.stack([cam[t:t + h, c:c + w] for t, c in zip(tops, lefts)])


@pytest.fixture(scope="module")
def real_fields():
    return learn_real_fields(camera_crops(20, 32, 32), 4, 8, 3000, seed=0)


def quadrant(r, c, h, w):
    return 2 * (r >= h // 2) + (c >= w // 2)


def whole_patches(h, w, size):
    """(r, c, top, left) of every pixel whose whole patch fits, anchored as the spec."""
    a = (size - 1) // 2
    for r in range(h):
        for c in range(w):
            top, left = r - a, c - a
            if top >= 0 and left >= 0 and top + size <= h and left + size <= w:
                yield r, c, top, left


# -- plain per-pixel loops ---------------------------------------------------------
def loop_binary1(img, dictionary):
    size, fields = dictionary.patch_size, [int(f) for f in dictionary.fields]
    h, w = img.shape
    out = [[Fraction(0)] * len(fields) for _ in range(4)]
    for r, c, top, left in whole_patches(h, w, size):
        pixels = [int(img[top + i, left + j]) for i in range(size) for j in range(size)]
        mean = Fraction(sum(pixels), len(pixels))
        code = sum(1 << t for t, p in enumerate(pixels) if p >= mean)
        dv = [bin(code ^ f).count("1") for f in fields]
        mu = Fraction(sum(dv), len(dv))
        for k, d in enumerate(dv):
            out[quadrant(r, c, h, w)][k] += max(Fraction(0), mu - d)
    return np.array([float(v) for q in out for v in q])


def loop_real(img, fields):
    size = fields.patch_size
    h, w = img.shape
    out = np.zeros((4, fields.num_fields))
    for r, c, top, left in whole_patches(h, w, size):
        p = img[top:top + size, left:left + size].astype(np.float64).ravel()
        x = (p - p.mean()) / np.sqrt(p.var(ddof=1) + 10)
        y = (x - fields.mean) @ fields.whitening
        z = np.sqrt(((y - fields.centres) ** 2).sum(axis=1))
        out[quadrant(r, c, h, w)] += np.maximum(0, z.mean() - z)
    return out.ravel()


def pooled_hardware(img, dictionary, params):
    h, w = img.shape
    return pool_features(extract_pfv(img, dictionary, params), [(0, 0, h - 1, w - 1)], params)[0]


# -- shapes, dtypes, determinism ---------------------------------------------------
def test_shapes_and_dtypes(real_fields):
    params = CoreParams(num_fields=16)
    d = random_dictionary(params)
    images = random_images(5, 12, 15)
    assert encode_real(images, real_fields).shape == (5, 32)
    assert encode_real(images, real_fields).dtype == np.float32
    for encode, dtype in ((encode_binary1, np.float32), (encode_binary2, np.int64)):
        fv = encode(images, d, params)
        assert fv.shape == (5, 64) and fv.dtype == dtype
        assert (fv >= 0).all()
        empty = encode(images[:0], d, params)
        assert empty.shape == (0, 64) and empty.dtype == dtype
    assert encode_real(images[:0], real_fields).shape == (0, 32)
    assert real_fields.centres.shape == (8, 16) and real_fields.whitening.shape == (16, 16)
    assert np.allclose(real_fields.whitening, real_fields.whitening.T)


def test_determinism(real_fields):
    images = camera_crops(20, 32, 32)
    again = learn_real_fields(images, 4, 8, 3000, seed=0)
    np.testing.assert_array_equal(again.centres, real_fields.centres)
    np.testing.assert_array_equal(again.whitening, real_fields.whitening)
    other = learn_real_fields(images, 4, 8, 3000, seed=1)
    assert not np.array_equal(other.centres, real_fields.centres)
    probe = random_images(4, 20, 20)
    np.testing.assert_array_equal(encode_real(probe, real_fields), encode_real(probe, again))
    params = CoreParams(num_fields=16)
    d = random_dictionary(params)
    for encode in (encode_binary1, encode_binary2):
        np.testing.assert_array_equal(encode(probe, d, params), encode(probe, d, params))


# -- binary2 is the hardware --------------------------------------------------------
@pytest.mark.parametrize("w, k, shape, fv_bits", [
    (4, 16, (3, 17, 23), None),
    (4, 16, (100, 32, 32), None),        # enough patches for the 2^16-code table
    (4, 16, (4, 32, 32), 5),             # saturated at fv_max = 31
    (3, 8, (12, 9, 11), None),           # table of 2^9 codes
    (5, 12, (3, 14, 13), None),          # T = 25: no table
    (2, 4, (3, 2, 3), None),             # the smallest image
])
def test_binary2_random_images(w, k, shape, fv_bits):
    params = CoreParams(patch_size=w, num_fields=k, fv_bits=fv_bits)
    d = random_dictionary(params)
    images = random_images(*shape, seed=w)
    fv = encode_binary2(images, d, params)
    want = np.stack([pooled_hardware(img, d, params) for img in images])
    np.testing.assert_array_equal(fv, want)
    if fv_bits:
        assert fv.max() == params.fv_max


def test_binary2_camera():
    params = CoreParams(num_fields=16)
    d = learn_dictionary(params, images=[skimage.data.camera()], num_patches=20_000, seed=0)
    images = camera_crops(90, 40, 52)              # 90 x 37 x 49 patches: the table path
    fv = encode_binary2(images, d, params)
    np.testing.assert_array_equal(fv, np.stack([pooled_hardware(img, d, params)
                                                for img in images]))
    # one image at a time takes the direct path: the same result
    np.testing.assert_array_equal(encode_binary2(images[:1], d, params), fv[:1])


# -- binary1 --------------------------------------------------------------------------
@pytest.mark.parametrize("w, k, shape", [
    (4, 8, (2, 9, 11)),                  # direct
    (3, 8, (10, 9, 11)),                 # table of 2^9 codes
    (2, 5, (2, 4, 5)),
])
def test_binary1_loop(w, k, shape):
    params = CoreParams(patch_size=w, num_fields=k)
    d = random_dictionary(params, seed=w)
    images = random_images(*shape, seed=k)
    fv = encode_binary1(images, d, params)
    want = np.stack([loop_binary1(img, d) for img in images])
    np.testing.assert_allclose(fv, want, rtol=1e-6, atol=1e-6)


def test_binary1_table_equals_direct():
    params = CoreParams(num_fields=16)
    d = random_dictionary(params)
    images = camera_crops(80, 32, 32)              # 80 x 841 patches >= 2^16: the table
    batch = encode_binary1(images, d, params)
    single = np.concatenate([encode_binary1(images[i:i + 1], d, params) for i in range(0, 80, 9)])
    np.testing.assert_allclose(batch[::9], single, rtol=1e-6)


# -- real ----------------------------------------------------------------------------
@pytest.mark.parametrize("w", [3, 4])
def test_real_loop(w):
    fields = learn_real_fields(camera_crops(10, 24, 24), w, 8, 2000, seed=w)
    images = np.concatenate([camera_crops(2, 10, 9), random_images(1, 10, 9)])
    fv = encode_real(images, fields)
    want = np.stack([loop_real(img, fields) for img in images])
    np.testing.assert_allclose(fv, want, rtol=1e-4, atol=1e-4)


def test_real_fields_checks():
    with pytest.raises(ValueError, match="centres"):
        RealFields(np.zeros((4, 9)), np.zeros(16), np.eye(16), 4)
    with pytest.raises(ValueError, match="whitening"):
        RealFields(np.zeros((4, 16)), np.zeros(16), np.eye(9), 4)
    with pytest.raises(ValueError, match="patch_size"):
        RealFields(np.zeros((4, 1)), np.zeros(1), np.eye(1), 1)


# -- bad input ------------------------------------------------------------------------
def test_bad_input(real_fields):
    params = CoreParams(num_fields=16)
    d = random_dictionary(params)
    good = random_images(2, 8, 8)
    for encode in (lambda x: encode_binary1(x, d, params), lambda x: encode_binary2(x, d, params),
                   lambda x: encode_real(x, real_fields)):
        with pytest.raises(TypeError, match="integer pixels"):
            encode(good.astype(np.float32))
        with pytest.raises(TypeError, match="integer pixels"):
            encode(good > 0)
        with pytest.raises(ValueError, match="3-D batch"):
            encode(good[0])
        with pytest.raises(ValueError, match="smaller than a 4x4 patch"):
            encode(random_images(2, 3, 8))
        with pytest.raises(ValueError, match="out of range"):
            encode(good.astype(np.int16) + 200)
    with pytest.raises(TypeError, match="Dictionary"):
        encode_binary1(good, d.fields, params)
    with pytest.raises(DictionaryError):
        encode_binary2(good, d, params.replace(num_fields=8))
    with pytest.raises(TypeError, match="RealFields"):
        encode_real(good, d)
    with pytest.raises(ValueError, match="num_patches"):
        learn_real_fields(good, 4, 16, 10)
    with pytest.raises(TypeError, match="patch_size"):
        learn_real_fields(good, 4.0, 4, 100)
    with pytest.raises(ValueError, match="smaller than a 9x9 patch"):
        learn_real_fields(good, 9, 4, 100)
    with pytest.raises(ValueError, match="empty batch"):
        learn_real_fields(good[:0], 4, 4, 100)
