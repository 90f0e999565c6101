"""The request checker in hardware: error codes and quadrant bounds against
model.pool, through random idle and backpressure, and its latency."""

import numpy as np
import pytest
from amaranth.hdl import unsigned

from brfcore import CoreParams
from brfcore.hdl.layouts import checked_layout, pack, request_layout, unpack
from brfcore.hdl.requests import RequestChecker
from brfcore.model.pool import check_requests, quadrants
from brfcore.sim.cases import Case, run_case
from brfcore.sim.engine import BenchConfig

from helpers import random_rects

SMALL = CoreParams(max_width=48, max_height=40, num_fields=8, max_quadrant=16)
TAG = unsigned(8)
EDGES = [[0, 0, 31, 31], [0, 0, 32, 31], [0, 0, 31, 33], [8, 16, 39, 47], [0, 0, 0, 0],
         [39, 47, 39, 47], [5, 9, 4, 9], [6, 6, 6, 5], [0, 0, 40, 10], [0, 0, 10, 48],
         [0, 47, 0, 48], [39, 0, 40, 0], [0, 0, 39, 47], [38, 46, 3, 2]]


def _rects(seed, n, shape):
    """Requests inside, across and outside `shape`, some inverted, some too large."""
    rng = np.random.default_rng(seed)
    inside = random_rects(rng, n, shape, 40)
    wild = np.stack([rng.integers(0, SMALL.max_height, n), rng.integers(0, SMALL.max_width, n),
                     rng.integers(0, SMALL.max_height, n), rng.integers(0, SMALL.max_width, n)], 1)
    return np.concatenate([inside, wild, EDGES])


def _run(params, rects, shape, **kw):
    """(result, [(error, quadrants (4, 4), tag)] of the outputs, in order): the
    words are decoded here and compared in _check, since the bounds of a
    request with an error are not specified."""
    layout = request_layout(params, TAG)
    inputs = [("i", pack(layout, {"r0": r0, "c0": c0, "r1": r1, "c1": c1, "tag": n % 256}))
              for n, (r0, c0, r1, c1) in enumerate(rects)]
    config = BenchConfig(inputs=inputs, outputs={"o": len(rects)},
                         constants={"height": shape[0], "width": shape[1]},
                         max_cycles=20 * len(rects) + 100, **kw)
    result = run_case(Case(config, {}), RequestChecker(params, tag=TAG), "amaranth")
    out = []
    for word in result.outputs["o"]:
        v = unpack(checked_layout(params, TAG), word)
        out.append((int(v.error), [[int(q.ra), int(q.rb), int(q.ca), int(q.cb)]
                                   for q in v.quadrants], int(v.tag)))
    return result, out


def _check(params, rects, shape, out):
    """Mismatches against the model, with the request index: only the codes
    where a request has an error (its bounds are not specified)."""
    codes, bounds = check_requests(rects, shape, params), quadrants(rects)
    assert len(out) == len(rects), f"{len(out)} results for {len(rects)} requests"
    bad = [(n, rects[n].tolist(), got) for n, got in enumerate(out)
           if got[0] != codes[n] or got[2] != n % 256
           or (codes[n] == 0 and got[1] != bounds[n].tolist())]
    assert not bad, f"{len(bad)} mismatching results, first: {bad[:5]}"
    return codes


@pytest.mark.parametrize("shape, idle, backpressure", [
    ((40, 48), 0.0, 0.0), ((40, 48), 0.3, 0.5), ((23, 45), 0.5, 0.3), ((40, 48), 0.0, 0.8)])
def test_codes_and_quadrants(shape, idle, backpressure):
    rects = _rects(sum(shape), 60, shape)
    result, out = _run(SMALL, rects, shape, idle=idle, backpressure=backpressure,
                       seed=shape[0])
    codes = _check(SMALL, rects, shape, out)
    assert set(codes.tolist()) == {0, 1, 2, 3}                 # every kind of answer
    assert result.violations == [], result.violations


@pytest.mark.parametrize("quadrant", [1, 7, 20])
def test_max_quadrant(quadrant):
    p = SMALL.replace(max_quadrant=quadrant)
    rects = _rects(quadrant, 40, (40, 48))
    _, out = _run(p, rects, (40, 48), backpressure=0.3, seed=quadrant)
    _check(p, rects, (40, 48), out)


def test_cycle_model():
    """One request a cycle, each result `latency` cycles after it."""
    rects = _rects(5, 30, (40, 48))
    result, out = _run(SMALL, rects, (40, 48))
    _check(SMALL, rects, (40, 48), out)
    n = len(rects)
    assert RequestChecker.latency == 2
    assert result.input_cycles == list(range(n))
    assert result.output_cycles["o"] == [c + RequestChecker.latency for c in range(n)]


def test_a_stall_loses_nothing():
    """With the output held back for long stretches, both stages fill, the
    input waits, and every request comes out once, in order."""
    rects = _rects(8, 40, (40, 48))
    result, out = _run(SMALL, rects, (40, 48), backpressure=0.9, seed=8)
    _check(SMALL, rects, (40, 48), out)
    gaps = [b - a for a, b in zip(result.input_cycles, result.input_cycles[1:])]
    assert max(gaps) > 3
