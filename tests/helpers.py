"""Helpers shared by the tests (tests/ is on pytest's path: `from helpers import ...`)."""

import numpy as np
import skimage.data
from amaranth.hdl import Value
from skimage.transform import resize

from brfcore import CoreParams
from brfcore.model import Dictionary, QuantizedClassifier, learn_dictionary
from brfcore.model.images import to_grey
from brfcore.sim.cases import compare

# a whole core small enough for every simulator in a test
CORE_SMALL = CoreParams(max_width=32, max_height=24, num_fields=8, num_classes=3, max_quadrant=8,
                   band_lines=18, mem_burst=4, mem_pending=2, request_depth=16)


def one_error_line(capsys, *needles):
    """The one line a refused command wrote on stderr ("brfcore ..."), holding
    every needle."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("brfcore"), err
    for needle in needles:
        assert needle in err[0], err[0]
    return err[0]


def random_dictionary(params, seed):
    """A dictionary of random fields for any (W, K)."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2, (params.num_fields, params.patch_size, params.patch_size))
    return Dictionary.from_bits(bits)


def random_classifier(params, seed, rows=None):
    """A class matrix of `rows` (default J) random rows over the full coefficient
    and bias ranges of `params`."""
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


async def put(ctx, port, word, *, idle=0.0, rng=None):
    """One transfer on a stream the testbench drives, after random idle cycles."""
    while idle and rng.random() < idle:
        await ctx.tick()
    ctx.set(Value.cast(port.payload), word)
    ctx.set(port.valid, 1)
    await ctx.tick().until(port.ready)
    ctx.set(port.valid, 0)


def texture(name, size, at=(0, 0)):
    image = to_grey(getattr(skimage.data, name)())
    crop = image[at[0]:at[0] + 2 * size[0], at[1]:at[1] + 2 * size[1]]
    return np.clip(np.round(resize(crop, size, anti_aliasing=True, preserve_range=True)),
                   0, 255).astype(np.uint8)


def synthetic_clip(frames, shape, targets, seed=0):
    """Frames of a real background (skimage's grass, slowly panning) with real
    textured targets pasted on it along smooth random paths; the true boxes
    (frames, T, 4). `targets`: [(texture name, (h, w), (row, col) start)]."""
    rng = np.random.default_rng(seed)
    background = texture("grass", (shape[0] + frames, shape[1] + frames))
    patches = [texture(name, size, at=(100, 100)) for name, size, _ in targets]
    velocity = rng.uniform(-1.5, 1.5, (len(targets), 2))
    clip, truth = [], []
    for f in range(frames):
        frame = background[f // 2:f // 2 + shape[0], f // 2:f // 2 + shape[1]].copy()
        boxes = []
        for (name, (h, w), (r, c)), patch, v in zip(targets, patches, velocity):
            wobble = 3 * np.sin(f / 4 + r) * np.array([1, -1])
            r1, c1 = np.round(np.array([r, c]) + f * v + wobble).astype(int)
            frame[r1:r1 + h, c1:c1 + w] = patch
            boxes.append([c1, r1, w, h])
        clip.append(frame)
        truth.append(boxes)
    return clip, np.array(truth, float)
