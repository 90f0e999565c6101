"""The integral-vector calculator in hardware, bit-exact against model.pool:
its strips summed by the summer's accumulators, as in the PFV store."""

import numpy as np
import pytest
from amaranth.hdl import Module, unsigned
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from brfcore import CoreParams
from brfcore.hdl.integral import IntegralVectorCalculator
from brfcore.hdl.summation import QuadrantSummer
from brfcore.hdl.layouts import checked_layout, iv_form_layout, pack, result_layout, unpack
from brfcore.model import pool_features
from brfcore.model.extract import pack_pfv
from brfcore.model.integral import query_cycles
from brfcore.model.pool import quadrants
from brfcore.sim.cases import Case, run_case
from brfcore.sim.engine import BenchConfig

from helpers import assert_matches

TAG = unsigned(8)
# 15 cells of 4 a row (an odd last one), 12 cell rows, a ring of 8
SMALL = CoreParams(num_fields=5, max_width=60, max_height=48, max_quadrant=16, iv_cell=4)


class IntegralBench(wiring.Component):
    """The calculator behind the summer's `x`, as hdl.band_pooler connects
    them: form items straight in, requests through the summer, FVs out."""

    def __init__(self, params, tag=TAG):
        self.params, self.tag = params, tag
        self.iv = IntegralVectorCalculator(params, tag=tag)
        super().__init__({
            "form": In(stream.Signature(iv_form_layout(params))),
            "i": In(stream.Signature(checked_layout(params, tag))),
            "o": Out(stream.Signature(result_layout(params, tag))),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.iv = iv = self.iv
        m.submodules.summer = summer = QuadrantSummer(self.params, tag=self.tag, strips=True)
        wiring.connect(m, wiring.flipped(self.form), iv.form)
        wiring.connect(m, wiring.flipped(self.i), summer.x)
        wiring.connect(m, summer.ext, iv.i)
        wiring.connect(m, iv.strip, summer.strip)
        wiring.connect(m, summer.o, wiring.flipped(self.o))
        return m


def _volume(params, seed, density=0.5):
    rng = np.random.default_rng(seed)
    bits = rng.random((params.max_height, params.max_width, params.num_fields)) < density
    return pack_pfv(bits)


def _form_items(params, volume, row):
    """The summer's sums of cell row `row`, as the pooler sends them."""
    c, layout = params.iv_cell, iv_form_layout(params)
    cells = volume.shape[1] // c
    items = []
    for x in range(0, cells, 2):
        single = x + 1 == cells                    # with its left neighbour
        left = x - 1 if single else x
        rect = [row * c, left * c, row * c + c - 1, (left + 2) * c - 1]
        sums = pool_features(volume, [rect], params)[0]
        items.append(("form", pack(layout, {"sums": [int(v) for v in sums], "row": row,
                                            "first": x == 0, "single": single})))
    return items


def _query(params, rect, n):
    bounds = quadrants([rect])[0]
    return ("i", pack(checked_layout(params, TAG), {
        "quadrants": [dict(zip(("ra", "rb", "ca", "cb"), map(int, b))) for b in bounds],
        "error": 0, "tag": n % 256}))


def _grid_rect(rng, params, rows):
    """A random on-grid request within cell rows [lo, hi)."""
    c, lo, hi = params.iv_cell, *rows
    quads = params.max_quadrant // c
    while True:
        m = 2 * int(rng.integers(1, quads + 1))
        n = 2 * int(rng.integers(1, quads + 1))
        if m <= hi - lo and n <= params.iv_cols:
            break
    g0 = int(rng.integers(lo, hi - m + 1))
    x0 = int(rng.integers(0, params.iv_cols - n + 1))
    return [g0 * c, x0 * c, (g0 + m) * c - 1, (x0 + n) * c - 1]


def iv_case(params, volume, schedule, *, idle=0.0, backpressure=0.0, seed=0):
    """`schedule`: cell rows to form (int) and requests (a rectangle), in order."""
    layout = result_layout(params, TAG)
    inputs, expected, rects = [], [], []
    for step in schedule:
        if isinstance(step, int):
            inputs += _form_items(params, volume, step)
            continue
        inputs.append(_query(params, step, len(rects)))
        fv = pool_features(volume, [step], params)[0]
        expected.append(pack(layout, {"fv": [int(v) for v in fv], "error": 0,
                                      "tag": len(rects) % 256}))
        rects.append(step)
    config = BenchConfig(inputs=inputs, outputs={"o": len(expected)}, idle=idle,
                         backpressure=backpressure, seed=seed,
                         max_cycles=20 * (len(inputs) * 40 + 100))
    return Case(config, {"o": expected}, {"o": lambda w: _describe(layout, w)},
                coords={"o": [tuple(r) for r in rects]})


def _describe(layout, word):
    v = unpack(layout, word)
    return {"fv": [int(v.fv[g]) for g in range(len(v.fv))], "tag": int(v.tag)}


def _sliding_schedule(params, rng, per_row=3):
    """Cell rows formed in order (the ring overwritten), requests on the rows in
    it, then cell rows formed again from row 1 (a band rebase)."""
    rows, ring = params.max_height // params.iv_cell, params.iv_rows
    schedule = []
    for g in range(rows):
        schedule.append(g)
        lo = max(0, g + 1 - ring)
        if g + 1 - lo >= 2:
            schedule += [_grid_rect(rng, params, (lo, g + 1)) for _ in range(per_row)]
    schedule += [1, 2, 3, 4] + [_grid_rect(rng, params, (1, 5)) for _ in range(per_row)]
    return schedule


@pytest.mark.parametrize("density", [0.5, 0.97])
def test_bit_exact_under_idle_and_backpressure(density):
    p = SMALL
    volume = _volume(p, 1, density)
    case = iv_case(p, volume, _sliding_schedule(p, np.random.default_rng(2)), idle=0.3,
                   backpressure=0.4, seed=5)
    result = run_case(case, IntegralBench(p), "amaranth")
    assert_matches(case, result)


def test_the_largest_quadrant_saturates():
    p = SMALL.replace(fv_bits=5)                   # quadrants of up to 256 counts, fv_max 31
    volume = _volume(p, 3, 0.9)
    rect = [0, 0, 31, 31]
    schedule = list(range(8)) + [rect, [0, 4, 31, 35], [8, 8, 15, 15]]
    case = iv_case(p, volume, schedule, backpressure=0.5, seed=1)
    assert max(pool_features(volume, [rect], p)[0]) == 31
    assert_matches(case, run_case(case, IntegralBench(p), "amaranth"))


def test_cycle_model():
    """Form items every 3 cycles (2 for a single), requests back to back with
    the output always ready: one request every query_cycles."""
    p = SMALL
    volume = _volume(p, 4)
    rects = [[0, 0, 31, 31], [0, 0, 7, 7 + 8], [8, 16, 23, 47], [0, 0, 31, 31]]
    case = iv_case(p, volume, [0, 1, 2, 3, 4, 5, 6, 7] + rects)
    bench = IntegralBench(p)
    result = run_case(case, bench, "amaranth")
    assert_matches(case, result)
    pairs, forms = 7, 8 * 8                        # 7 pairs and a single per cell row
    form_cycles = [0]
    for n in range(1, forms):
        form_cycles.append(form_cycles[-1] + (2 if (n - 1) % 8 == pairs else 3))
    assert result.input_cycles[:forms] == form_cycles
    start = form_cycles[-1] + 2                    # a row's last item is its single
    want = [start]
    for rect in rects[:-1]:
        want.append(want[-1] + query_cycles(rect, p))
    assert result.input_cycles[forms:] == want
    assert result.output_cycles["o"] == [t + query_cycles(r, p) for t, r in zip(want, rects)]
    assert [bench.iv.cycles_for([b[1] - b[0] for b in quadrants([r])[0]]) for r in rects] == \
        [query_cycles(r, p) for r in rects]


def test_icarus():
    """The emitted Verilog on Icarus, same cycles as Amaranth's simulator."""
    p = SMALL.replace(num_fields=3)
    volume = _volume(p, 6)
    schedule = _sliding_schedule(p, np.random.default_rng(7), per_row=1)
    case = iv_case(p, volume, schedule, idle=0.2, backpressure=0.3, seed=3)
    amaranth = run_case(case, IntegralBench(p), "amaranth")
    icarus = run_case(case, IntegralBench(p), "icarus")
    assert_matches(case, icarus)
    assert icarus.output_cycles == amaranth.output_cycles
    assert icarus.input_cycles == amaranth.input_cycles
