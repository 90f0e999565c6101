"""How far the integer PFV rule is from the real-valued one.

The real rule is PFV_k = DV_k < mu - m*sigma over the real numbers (mu, sigma
of the K distances). `exact_rule` decides it without rounding (squaring both
sides of K*DV_k < S - m*sqrt(V)); `float_rule` is what a float64 program
computes, which rounds at exact ties. The integer rule of docs/spec.md differs
from the exact one only through the floor of its square root.
"""

import numpy as np

from .binarize import patch_codes
from .extract import activate, distances

__all__ = ["float_rule", "exact_rule", "disagreement"]


def exact_rule(dv, params):
    """PFV bits by the real-valued rule, decided exactly in integers."""
    dv = np.asarray(dv, np.int64)
    k = params.num_fields
    s = dv.sum(axis=-1, keepdims=True)
    v = k * (dv * dv).sum(axis=-1, keepdims=True) - s * s
    m, f = params.sparsity_fixed, params.sparsity_frac_bits
    n = (s - k * dv) << f                      # 2^F (S - K DV) > M sqrt(V) ?
    n2, mv = n.astype(object) ** 2, (m * m) * v.astype(object)
    if m >= 0:                                 # n > |M| sqrt(V)
        return (n > 0) & (n2 > mv).astype(bool)
    return (n > 0) | (n2 < mv).astype(bool)    # n > -|M| sqrt(V)


def float_rule(dv, params):
    """PFV bits by the real-valued rule, in float64."""
    dv = np.asarray(dv, np.float64)
    mu = dv.mean(axis=-1, keepdims=True)
    sigma = np.sqrt(np.maximum(0.0, (dv * dv).mean(axis=-1, keepdims=True) - mu * mu))
    return dv < mu - params.sparsity * sigma


def disagreement(frames, dictionary, params):
    """Bits per million where the integer PFV differs from the exact real rule
    and from its float64 version, over every whole patch of the frames."""
    codes = np.concatenate([patch_codes(f, params).reshape(-1) for f in frames])
    unique, counts = np.unique(codes, return_counts=True)
    dv = distances(unique, dictionary)
    integer = activate(dv, params)
    total_bits = int(counts.sum()) * params.num_fields
    report = {"patches": int(counts.sum()), "bits": total_bits}
    for name, rule in (("exact", exact_rule), ("float64", float_rule)):
        n = int(((integer != rule(dv, params)).sum(axis=1) * counts).sum())
        report[f"vs_{name}_per_million"] = 1e6 * n / total_bits
    return report
