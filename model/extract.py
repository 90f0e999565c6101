"""Pixel feature vectors of a whole frame (docs/spec.md sections 1-4).

For the patch code b of a pixel and the K fields D_k:

    DV_k = popcount(b ^ D_k)                      Hamming distances, 0..T
    S = sum DV_k,  Q = sum DV_k^2,  V = K*Q - S^2  (V = K^2 * variance)
    R = floor(sqrt(M^2 V)) if M >= 0              2^F * |m| * K * sigma, rounded
        ceil(sqrt(M^2 V))  if M < 0               toward the exact decision
    X = (S << F) - sign(M) * R                    ~ K * 2^F * (mu - m*sigma)
    AT = clamp(ceil(X / (K << F)), 0, T+1)        activation threshold, integer
    PFV_k = DV_k < AT                             = DV_k < mu - m*sigma, exactly

with m = M / 2^F. The rounding of R never changes a bit: the compare is
K*DV_k*2^F < X between integers, and for an integer a, a > sqrt(x) iff
a > floor(sqrt(x)) and sqrt(x) > a iff ceil(sqrt(x)) > a.

The volume is (H, X, ceil(K/8)) uint8: bit k of a pixel's vector is bit k%8 of
byte k//8. Pixels whose patch leaves the frame (the border) get PFV = 0.
"""

import numpy as np

from .binarize import check_frame, patch_codes
from .dictionary import Dictionary

__all__ = ["isqrt_array", "activation_levels", "activate", "distances",
           "pfv_of_codes", "extract_pfv", "extract_pfv_packed", "unpack_pfv",
           "pack_pfv", "ActivationTable"]

_LUT_MAX_BITS = 16


def isqrt_array(n):
    """floor(sqrt(n)) of a non-negative int64 array, exact below 2^52."""
    n = np.asarray(n, dtype=np.int64)
    if n.size and (n.min() < 0 or n.max() >= 1 << 52):
        raise ValueError("isqrt_array takes 0 <= n < 2^52")
    r = np.floor(np.sqrt(n.astype(np.float64))).astype(np.int64)
    r -= (r * r > n)
    r += ((r + 1) * (r + 1) <= n)
    return r


def activation_levels(dist_sum, dist_sq_sum, params):
    """AT, the integer activation threshold, from S and Q (arrays of any shape)."""
    k, t, m, f = params.num_fields, params.patch_bits, params.sparsity_fixed, \
        params.sparsity_frac_bits
    s = np.asarray(dist_sum, dtype=np.int64)
    q = np.asarray(dist_sq_sum, dtype=np.int64)
    radicand = (m * m) * (k * q - s * s)
    root = isqrt_array(radicand)
    if m < 0:
        root += root * root < radicand                   # ceil
    x = (s << f) - root if m >= 0 else (s << f) + root
    step = k << f
    return np.clip(-((-x) // step), 0, t + 1)           # ceil(x / step), clamped


def distances(codes, dictionary):
    """DV: (..., K) uint8 Hamming distances of codes to every field."""
    codes = np.asarray(codes).astype(np.uint64)
    return np.bitwise_count(codes[..., None] ^ dictionary.fields).astype(np.uint8)


def activate(dv, params):
    """PFV bits (..., K) bool from distance vectors (..., K)."""
    dv = np.asarray(dv)
    s = dv.sum(axis=-1, dtype=np.int64)
    q = (dv.astype(np.int64) ** 2).sum(axis=-1)
    return dv < activation_levels(s, q, params)[..., None]


def pack_pfv(bits):
    """(..., K) bool -> (..., ceil(K/8)) uint8, little bit order."""
    return np.packbits(bits, axis=-1, bitorder="little")


def unpack_pfv(volume, num_fields):
    """(..., ceil(K/8)) uint8 -> (..., K) bool."""
    return np.unpackbits(volume, axis=-1, count=num_fields, bitorder="little").astype(bool)


def pfv_of_codes(codes, dictionary, params, *, chunk=1 << 16):
    """Packed PFVs of an array of codes, computed directly (any T)."""
    codes = np.asarray(codes)
    flat = codes.reshape(-1)
    out = np.empty((flat.size, (params.num_fields + 7) // 8), np.uint8)
    for start in range(0, flat.size, chunk):
        part = flat[start:start + chunk]
        out[start:start + part.size] = pack_pfv(activate(distances(part, dictionary), params))
    return out.reshape(codes.shape + (out.shape[-1],))


class ActivationTable:
    """The PFV of every possible code, for T <= 16: extraction is one lookup."""

    @staticmethod
    def fits(params):
        """Whether the 2^T codes of `params` are few enough for a table."""
        return params.patch_bits <= _LUT_MAX_BITS

    def __init__(self, dictionary, params):
        if not self.fits(params):
            raise ValueError(f"a lookup table needs W*W <= {_LUT_MAX_BITS}, "
                             f"not {params.patch_bits}: use extract_pfv_packed")
        dictionary.check(params)
        self.params = params
        self.table = pfv_of_codes(np.arange(1 << params.patch_bits), dictionary, params)

    def __call__(self, codes):
        return np.take(self.table, codes, axis=0)


def _into_volume(frame_shape, pfv_inner, params):
    a, w = params.patch_anchor, params.patch_size
    volume = np.zeros(frame_shape + ((params.num_fields + 7) // 8,), np.uint8)
    volume[a:a + frame_shape[0] - w + 1, a:a + frame_shape[1] - w + 1] = pfv_inner
    return volume


def extract_pfv(frame, dictionary, params, *, table=None):
    """The PFV volume of a frame: (H, X, ceil(K/8)) uint8.

    Uses a lookup table over all 2^T codes when T <= 16 (pass a prebuilt
    `ActivationTable` to reuse it across frames), else the packed-bit path.
    """
    frame = check_frame(frame, params)
    _check_dictionary(dictionary, params)
    if not ActivationTable.fits(params):
        return extract_pfv_packed(frame, dictionary, params)
    table = table or ActivationTable(dictionary, params)
    return _into_volume(frame.shape, table(patch_codes(frame, params)), params)


def extract_pfv_packed(frame, dictionary, params):
    """The PFV volume through XOR + popcount on packed codes: any W, any K."""
    frame = check_frame(frame, params)
    _check_dictionary(dictionary, params)
    codes = patch_codes(frame, params)
    unique, inverse = np.unique(codes, return_inverse=True)     # natural images repeat codes
    pfv = np.take(pfv_of_codes(unique, dictionary, params), inverse.reshape(codes.shape), axis=0)
    return _into_volume(frame.shape, pfv, params)


def _check_dictionary(dictionary, params):
    if not isinstance(dictionary, Dictionary):
        raise TypeError(f"dictionary must be a Dictionary, not {type(dictionary).__name__}")
    dictionary.check(params)
