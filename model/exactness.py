"""How far the integer PFV rule is from the real-valued one.

The real rule is PFV_k = DV_k < mu - m*sigma over the real numbers (mu, sigma
of the K distances). `exact_rule` decides it without rounding (squaring both
sides of K*DV_k < S - m*sqrt(V)); `float_rule` is what a float64 program
computes, which rounds at exact ties. The integer rule of docs/spec.md differs
from the exact one only through the floor of its square root.
"""

import numpy as np

from .binarize import patch_codes
from .extract import activate, distances, isqrt_array

__all__ = ["float_rule", "exact_rule", "sigma_path_rule", "disagreement"]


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


def sigma_path_rule(dv, params, sigma_frac_bits):
    """The paper's order of operations in fixed point, for comparison: sigma
    first, floor(2^G K sigma) = isqrt(V << 2G), then times M. Not exact."""
    dv = np.asarray(dv, np.int64)
    k, g, f = params.num_fields, sigma_frac_bits, params.sparsity_frac_bits
    s = dv.sum(axis=-1, keepdims=True)
    v = k * (dv * dv).sum(axis=-1, keepdims=True) - s * s
    x = (s << (f + g)) - params.sparsity_fixed * isqrt_array(v << (2 * g))
    return (k * dv) << (f + g) < x


def float_rule(dv, params):
    """PFV bits by the real-valued rule, in float64."""
    dv = np.asarray(dv, np.float64)
    mu = dv.mean(axis=-1, keepdims=True)
    sigma = np.sqrt(np.maximum(0.0, (dv * dv).mean(axis=-1, keepdims=True) - mu * mu))
    return dv < mu - params.sparsity * sigma


def disagreement(frames, dictionary, params, *, sigma_frac_bits=(0, 4, 8)):
    """Bits per million, over every whole patch of the frames, where the
    integer PFV ("vs_exact"), a float64 program, and the sigma-first fixed
    point path with G fractional bits each differ from the exact real rule."""
    codes = np.concatenate([patch_codes(f, params).reshape(-1) for f in frames])
    unique, counts = np.unique(codes, return_counts=True)
    dv = distances(unique, dictionary)
    integer = activate(dv, params)
    total_bits = int(counts.sum()) * params.num_fields
    report = {"patches": int(counts.sum()), "bits": total_bits}
    exact = exact_rule(dv, params)
    rules = {"vs_exact": integer, "float64_vs_exact": float_rule(dv, params)}
    for g in sigma_frac_bits:
        rules[f"sigma_path_g{g}_vs_exact"] = sigma_path_rule(dv, params, g)
    for name, bits in rules.items():
        n = int(((bits != exact).sum(axis=1) * counts).sum())
        report[f"{name}_per_million"] = round(1e6 * n / total_bits, 3)
    return report
