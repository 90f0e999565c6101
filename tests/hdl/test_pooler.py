"""Requests over a frame's PFVs: quadrant sums in hardware against the model."""

import numpy as np
import pytest
from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.wiring import Out

from brfcore import CoreParams
from brfcore.hdl.pooler import FramePooler
from brfcore.hdl.summation import summer_cycles
from brfcore.model import extract_pfv
from brfcore.model.pool import check_requests, quadrants
from brfcore.model.store import SUMMER_READ_TAIL, request_cycles
from brfcore.sim.cases import pool_case, run_case

from helpers import assert_matches, learned_dictionary, random_rects

SMALL = CoreParams(max_width=48, max_height=40, num_fields=8, max_quadrant=16)


@pytest.fixture(scope="module")
def volume(camera):
    return extract_pfv(camera[200:240, 150:198], learned_dictionary(SMALL), SMALL)


def _rects(rng, n, shape=(40, 48), side=33):
    return random_rects(rng, n, shape, side)


EDGES = [[0, 0, 31, 31], [8, 16, 39, 47], [0, 0, 0, 0], [39, 47, 39, 47], [3, 3, 3, 9],
         [4, 4, 12, 4], [0, 0, 32, 31], [0, 0, 40, 10], [0, 0, 10, 48], [5, 9, 4, 9],
         [6, 6, 6, 5], [0, 0, 39, 47]]


def _run(volume, rects, params=SMALL, **kw):
    case = pool_case(params, volume, rects, **kw)
    dut = FramePooler(params, tag=unsigned(8), init=case.memory, size=case.frame_size)
    result = run_case(case, dut, "amaranth")
    assert_matches(case, result)
    return case, result


@pytest.mark.parametrize("lanes", [1, 2, 16])
def test_random_and_edge_requests(volume, lanes):
    rects = np.concatenate([_rects(np.random.default_rng(1), 25), EDGES])
    codes = check_requests(rects, (40, 48), SMALL)
    assert set(codes.tolist()) == {0, 1, 2, 3}                 # every kind of answer
    _run(volume, rects, SMALL.replace(sum_lanes=lanes), idle=0.3, backpressure=0.3, seed=2)


@pytest.mark.parametrize("lanes", [1, 16])
def test_counts_saturate(volume, lanes):
    """fv_bits = 5: a quadrant of up to 256 pixels saturates at 31 (docs/spec.md section 5)."""
    p = SMALL.replace(fv_bits=5, sum_lanes=lanes)
    rects = np.concatenate([_rects(np.random.default_rng(13), 10), EDGES])
    case, _ = _run(volume, rects, p, idle=0.2, backpressure=0.3, seed=14)
    fvs = np.array([case.decode["o"](w)["fv"] for w in case.expected["o"]])
    assert (fvs == 31).any() and ((fvs > 0) & (fvs < 31)).any()     # both kinds occur


def test_a_full_request_fifo_holds_the_requester(volume):
    """With room for two requests, the requester waits; nothing is lost."""
    p = SMALL.replace(request_depth=2)
    rects = np.concatenate([_rects(np.random.default_rng(9), 12), EDGES[:4]])
    case = pool_case(p, volume, rects, backpressure=0.5, seed=10)
    dut = FramePooler(p, tag=unsigned(8), init=case.memory, size=case.frame_size)
    result = run_case(case, dut, "amaranth")
    assert_matches(case, result)
    assert max(b - a for a, b in zip(result.input_cycles, result.input_cycles[1:])) > 10


def test_detection_pattern(volume):
    """The paper's sliding windows, scaled to the frame: 16 x 16, step 8."""
    rects = [[r, c, r + 15, c + 15] for r in range(0, 25, 8) for c in range(0, 33, 8)]
    _run(volume, rects, backpressure=0.2, seed=3)


@pytest.mark.parametrize("lanes", [1, 4, 16])
def test_cycle_model(volume, lanes):
    p = SMALL.replace(sum_lanes=lanes)
    rects = np.concatenate([_rects(np.random.default_rng(4), 8), EDGES])
    case, result = _run(volume, rects, p)
    codes = check_requests(rects, (40, 48), SMALL)
    spans = [None if code else [(int(b - a), int(d - c)) for a, b, c, d in q]
             for code, q in zip(codes, quadrants(rects))]
    # the summer's own figures are the specification's (model.store.request_cycles)
    assert [summer_cycles(s, lanes) for s in spans] == [request_cycles(r, p) for r in rects]
    out = result.output_cycles["o"]
    assert out[0] == FramePooler.request_latency + summer_cycles(spans[0], lanes)
    assert [b - a for a, b in zip(out, out[1:])] == [summer_cycles(s, lanes) for s in spans[1:]]


class _ReadingBench(wiring.Component):
    """FramePooler, counting the summer's breaks of its `reading` contract
    (docs/spec.md section 9): a read issued (rd.count != 0) with `reading` low, or
    a result whose reads did not end SUMMER_READ_TAIL cycles before it (`reading`
    low on exactly the SUMMER_READ_TAIL cycles before the result's first)."""

    def __init__(self, params, **kw):
        self.dut = FramePooler(params, **kw)
        super().__init__(dict(self.dut.signature.members) | {"violations": Out(16)})

    def elaborate(self, platform):
        m = Module()
        m.submodules.dut = dut = self.dut
        for path, member, outer in self.signature.flatten(self):
            if path[0] in dut.signature.members:
                inner = dut
                for name in path:
                    inner = getattr(inner, name) if isinstance(name, str) else inner[name]
                m.d.comb += (inner.eq(outer) if member.flow == wiring.In else outer.eq(inner))
        summer = dut._summer
        quiet, was_valid = Signal(8), Signal()          # cycles `reading` has been low
        m.d.sync += [quiet.eq(Mux(summer.reading, 0, Mux(quiet == 255, 255, quiet + 1))),
                     was_valid.eq(summer.o.valid)]
        bad = ((summer.rd.count != 0) & ~summer.reading) | \
            (summer.o.valid & ~was_valid & (quiet != SUMMER_READ_TAIL))
        with m.If(bad):
            m.d.sync += self.violations.eq(self.violations + 1)
        return m


@pytest.mark.parametrize("lanes", [1, 16])
def test_reads_only_while_reading(volume, lanes):
    """Every read of the summer comes while `reading` is high, which falls
    SUMMER_READ_TAIL cycles before the result: random idle and backpressure."""
    p = SMALL.replace(sum_lanes=lanes)
    rects = np.concatenate([_rects(np.random.default_rng(11), 12), EDGES])
    case = pool_case(p, volume, rects, idle=0.4, backpressure=0.4, seed=12)
    case.config.probes, case.probes = ["violations"], {"violations": 0}
    dut = _ReadingBench(p, tag=unsigned(8), init=case.memory, size=case.frame_size)
    assert_matches(case, run_case(case, dut, "amaranth"))


def test_frame_written_from_the_extractor_stream(camera):
    """The PFV stream in FeatureExtractor's item layout, then requests."""
    d = learned_dictionary(SMALL)
    frame = camera[100:130, 300:340]
    volume = extract_pfv(frame, d, SMALL)
    rects = np.concatenate([_rects(np.random.default_rng(5), 10, frame.shape, 20),
                            [[0, 0, 29, 39], [0, 0, 30, 5]]])
    case = pool_case(SMALL, volume, rects, via_stream=True, idle=0.1, seed=6)
    result = run_case(case, FramePooler(SMALL, tag=unsigned(8)), "amaranth")
    assert_matches(case, result)


def test_icarus_at_k_100(camera, dictionary):
    p = CoreParams(max_width=40, max_height=24)
    volume = extract_pfv(camera[300:324, 100:140], dictionary, p)
    rects = np.concatenate([_rects(np.random.default_rng(7), 6, (24, 40), 24),
                            [[0, 0, 23, 39], [2, 2, 1, 5]]])
    case = pool_case(p, volume, rects, idle=0.2, backpressure=0.2, seed=8)
    result = run_case(case, FramePooler(p, tag=unsigned(8), init=case.memory,
                                        size=case.frame_size), "icarus")
    assert_matches(case, result)
