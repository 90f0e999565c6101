"""A plain per-pixel reading of docs/spec.md: slow and obvious, for tests only.

It shares no code with the fast paths so that each checks the other.
"""

from fractions import Fraction

import numpy as np

__all__ = ["reference_pfv", "reference_pixel", "reference_fv", "reference_likelihoods"]


def reference_pixel(frame, r, c, fields, params):
    """The K PFV bits of pixel (r, c) as a list of 0/1."""
    w, k = params.patch_size, params.num_fields
    height, width = len(frame), len(frame[0])
    top, left = r - params.patch_anchor, c - params.patch_anchor
    if top < 0 or left < 0 or top + w > height or left + w > width:
        return [0] * k                                     # border pixel
    pixels = [int(frame[top + i][left + j]) for i in range(w) for j in range(w)]
    mean = Fraction(sum(pixels), w * w)
    code = sum(1 << t for t, p in enumerate(pixels) if p >= mean)
    dv = [bin(code ^ int(f)).count("1") for f in fields]
    s, q = sum(dv), sum(d * d for d in dv)
    m = Fraction(params.sparsity)
    bits = []
    for d in dv:
        # d < s/k - m*sqrt(k*q - s*s)/k  <=>  s - k*d > m*sqrt(v), decided exactly
        a, v = s - k * d, k * q - s * s
        if m >= 0:
            fire = a > 0 and a * a > m * m * v
        else:
            fire = a > 0 or a * a < m * m * v
        bits.append(1 if fire else 0)
    return bits


def reference_pfv(frame, dictionary, params):
    """(H, X, K) uint8 of 0/1: the PFV of every pixel."""
    frame = np.asarray(frame)
    fields = [int(f) for f in dictionary.fields]
    out = np.zeros(frame.shape + (params.num_fields,), np.uint8)
    for r in range(frame.shape[0]):
        for c in range(frame.shape[1]):
            out[r, c] = reference_pixel(frame, r, c, fields, params)
    return out


def reference_fv(pfv_bits, rect, params):
    """The 4K feature vector of one rectangle (r0, c0, r1, c1), corners inclusive."""
    r0, c0, r1, c1 = rect
    rm, cm = r0 + (r1 - r0 + 1) // 2, c0 + (c1 - c0 + 1) // 2
    quadrants = [(r0, rm, c0, cm), (r0, rm, cm, c1 + 1),
                 (rm, r1 + 1, c0, cm), (rm, r1 + 1, cm, c1 + 1)]
    fv = []
    for ra, rb, ca, cb in quadrants:
        for k in range(params.num_fields):
            total = sum(int(pfv_bits[r, c, k]) for r in range(ra, rb) for c in range(ca, cb))
            fv.append(min(total, params.fv_max))
    return fv


def reference_likelihoods(fv, coefs, bias):
    """CL_j = b_j + sum_g C_jg * FV_g, and the label: the first largest."""
    cl = [int(b) + sum(int(c) * int(x) for c, x in zip(row, fv)) for row, b in zip(coefs, bias)]
    return cl, cl.index(max(cl))
