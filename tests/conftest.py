import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.model import default_dictionary, learn_dictionary
from brfcore.model.images import bundled_image


@pytest.fixture(scope="session")
def params():
    return CoreParams()


@pytest.fixture(scope="session")
def dictionary():
    return default_dictionary()


@pytest.fixture(scope="session")
def camera():
    return bundled_image("camera")


def random_dictionary(params, seed):
    """A dictionary of random fields for any (W, K)."""
    from brfcore.model import Dictionary
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2, (params.num_fields, params.patch_size, params.patch_size))
    return Dictionary.from_bits(bits)


def random_classifier(params, seed, rows=None):
    """A class matrix of `rows` (default J) random rows over the full coefficient
    and bias ranges of `params`."""
    from brfcore.model import QuantizedClassifier
    rows = params.num_classes if rows is None else rows
    rng = np.random.default_rng(seed)
    coefs = rng.integers(*params.coef_range, (rows, params.feature_len), endpoint=True)
    bias = rng.integers(*params.bias_range, rows, endpoint=True)
    return QuantizedClassifier(coefs, bias, np.arange(rows))


def learned_dictionary(params, seed=0):
    """A small learned dictionary for any (W, K): real fields, quickly."""
    return learn_dictionary(params, image_names=("camera", "brick", "coins"),
                            num_patches=20_000, seed=seed, max_iter=50)


def assert_matches(case, result):
    """Every output equals the golden model's, and the stream rules held."""
    from brfcore.sim.cases import compare
    count, first = compare(case, result)
    report = "\n".join(f"  {m.port}[{m.index}] at (row, col) {m.coord}: expected {m.expected}"
                       f", got {m.got}" for m in first)
    assert count == 0, f"{count} mismatching outputs:\n{report}"
    assert result.violations == [], result.violations


def random_rects(rng, n, shape, side):
    """n rectangles at random corners inside `shape`, sides 1..side, clipped to it."""
    r0, c0 = rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)
    r1 = np.minimum(shape[0] - 1, r0 + rng.integers(0, side, n))
    c1 = np.minimum(shape[1] - 1, c0 + rng.integers(0, side, n))
    return np.stack([r0, c0, r1, c1], 1)
