"""The PFV store through external memory: frames in, groups of requests served from the band."""

import numpy as np
import pytest
from amaranth.hdl import Module, ResetInserter, unsigned
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from brfcore import CoreParams
from brfcore.model import extract_pfv
from brfcore.model.pool import check_requests
from brfcore.model.store import band_schedule
from brfcore.model.store import request_cycles
from brfcore.hdl.avalon import AvalonResetGuard
from brfcore.hdl.band_pooler import BandPooler
from brfcore.sim.cases import band_case, pfv_items, run_case
from brfcore.sim.memory_model import AvalonMemoryModel, BandPoolerBench, MemoryTiming

from conftest import assert_matches, learned_dictionary, random_rects

# 24 x 40 frames, quadrants up to 6: the tallest request has 12 rows
SMALL = CoreParams(max_width=24, max_height=40, num_fields=8, max_quadrant=6, request_depth=64,
                   mem_burst=4, mem_pending=2, band_lines=12)
RANDOM_MEMORY = MemoryTiming(wait=60, latency=3, spread=7, gap=40, seed=5)


@pytest.fixture(scope="module")
def volume(camera):
    return extract_pfv(camera[200:240, 150:174], learned_dictionary(SMALL), SMALL)


def _rects(rng, n, shape=(40, 24), side=13):
    return random_rects(rng, n, shape, side)


WINDOWS = np.array([[r, c, r + 11, c + 11] for r in range(0, 29, 4) for c in range(0, 13, 6)])
BAD = np.array([[0, 0, 40, 3], [5, 5, 4, 9], [3, 3, 3, 2], [0, 0, 13, 3], [39, 0, 39, 30]])


def _run(params, frames, groups, timing=RANDOM_MEMORY, simulator="amaranth", **kw):
    case = band_case(params, frames, groups, **kw)
    result = run_case(case, BandPoolerBench(params, tag=unsigned(8), timing=timing), simulator)
    assert_matches(case, result)          # FVs, codes, tags; no Avalon rule broken; all groups done
    return case, result


def test_frames_and_groups_under_random_memory_timing(volume):
    """Five frames (two malformed), each with its group, requests meeting frames
    still coming in, buffers reused only once their group is done."""
    rng = np.random.default_rng(1)
    groups = [np.concatenate([_rects(rng, 10), BAD]), WINDOWS, _rects(rng, 6, (30, 24)),
              [[0, 0, 3, 3], [10, 2, 14, 9]], _rects(rng, 3)]
    frames = [volume, volume[::-1].copy(), (volume, 24 * 30 + 5), volume[:, ::-1].copy(),
              (volume, 3)]
    assert set(check_requests(groups[0], (40, 24), SMALL).tolist()) == {0, 1, 2, 3}
    _run(SMALL, frames, groups, idle=0.2, backpressure=0.3, seed=2)


@pytest.mark.parametrize("band_lines", [12, 14, 21, 40])
def test_band_lines(volume, band_lines):
    """Any R from the tallest request to the frame height; requests in any order."""
    p = SMALL.replace(band_lines=band_lines)
    rng = np.random.default_rng(band_lines)
    _run(p, [volume, volume.copy()], [WINDOWS, _rects(rng, 16)], backpressure=0.2,
         seed=band_lines)


@pytest.mark.parametrize("burst, pending", [(1, 1), (3, 1), (24, 2), (32, 8)])
def test_burst_and_pending(volume, burst, pending):
    p = SMALL.replace(mem_burst=burst, mem_pending=pending)
    _run(p, [volume], [np.concatenate([WINDOWS[::3], BAD[:2]])], idle=0.1, seed=burst)


@pytest.mark.parametrize("band_lines, burst, pending, latency, order, lanes", [
    (12, 4, 2, 3, "windows", 16),     # every band move waits for 4 lines
    (14, 4, 1, 9, "windows", 16),     # 2 lines prefetched; one burst in flight: latency-bound
    (16, 8, 3, 5, "windows", 2),      # the band runs ahead of a 2-lane summer: no wait at all
    (16, 8, 3, 5, "windows", 16),     # ... but not of a 16-lane one: fetch-bound
    (12, 4, 2, 3, "sorted", 4),
    (20, 8, 3, 7, "random", 1),       # rebases: the band goes back up
])
def test_cycle_model(volume, band_lines, burst, pending, latency, order, lanes):
    """Result cycles equal model.store.band_schedule for a wait-free memory."""
    p = SMALL.replace(band_lines=band_lines, mem_burst=burst, mem_pending=pending,
                      sum_lanes=lanes)
    rects = WINDOWS if order == "windows" else _rects(np.random.default_rng(band_lines), 30)
    if order == "sorted":
        rects = rects[np.argsort(rects[:, 0], kind="stable")]
    rects = np.concatenate([[[0, 0, 3, 3]], rects])            # starts inside the full band
    case = band_case(p, [volume], [rects])
    case.config.lanes = False                                   # the frame first, then the requests
    result = run_case(case, BandPoolerBench(p, tag=unsigned(8), timing=MemoryTiming(
        latency=latency)), "amaranth")
    assert_matches(case, result)
    out = result.output_cycles["o"]
    model = band_schedule(rects, p, (40, 24), latency=latency,
                          start=out[0] - request_cycles(rects[0], p))
    assert out == model
    back_to_back = [b - a for a, b in zip(out, out[1:])] == [request_cycles(r, p)
                                                               for r in rects[1:]]
    if band_lines == 16:       # a slide of 4 lines is prefetched in time for 2 lanes only
        assert back_to_back == (lanes == 2)


def test_next_frame_waits_for_its_buffer(volume):
    """Frame 2 overwrites frame 0's buffer only after group 0 is done: with
    group 0 held back, frame 2's first item waits for it."""
    case = band_case(SMALL, [volume] * 3, [WINDOWS[:2], WINDOWS[:1], WINDOWS[:1]])
    late = 6000
    case.config.inputs = [(item[0], item[1], late) if item[0] == "i" else item
                          for item in case.config.inputs]
    result = run_case(case, BandPoolerBench(SMALL, tag=unsigned(8)), "amaranth")
    assert_matches(case, result)
    frame2_first = result.input_cycles[2 * volume.shape[0] * volume.shape[1]]
    group0_done = result.output_cycles["o"][1]
    assert late < group0_done <= frame2_first     # held until its buffer was read


@pytest.mark.full          # the same store runs on both in test_region_classifier.py
@pytest.mark.parametrize("simulator", ["icarus", "verilator"])
def test_verilog_at_k_100(camera, dictionary, simulator):
    p = CoreParams(max_width=40, max_height=32, max_quadrant=8, request_depth=32, mem_burst=8,
                   mem_pending=4, band_lines=16)
    volume = extract_pfv(camera[300:332, 100:140], dictionary, p)
    rng = np.random.default_rng(7)
    groups = [np.concatenate([_rects(rng, 6, (32, 40), 17), [[0, 0, 15, 15], [2, 2, 1, 5]]]),
              [[r, c, r + 15, c + 15] for r in range(0, 17, 8) for c in range(0, 25, 8)]]
    _run(p, [volume, volume[::-1].copy()], groups, simulator=simulator, idle=0.2,
         backpressure=0.2, seed=8)


class _ResetBench(wiring.Component):
    """BandPooler reset by a transfer on `reset`, behind AvalonResetGuard, on the memory model."""

    def __init__(self, params, timing):
        self.params, self.timing = params, timing
        self.dut = BandPooler(params, tag=unsigned(8))
        members = dict(self.dut.signature.members)
        del members["mem"]
        super().__init__(members | {"reset": In(stream.Signature(1)), "violations": Out(32)})

    def elaborate(self, platform):
        m = Module()
        p = self.params
        m.submodules.dut = ResetInserter({"sync": self.reset.valid})(self.dut)
        m.submodules.guard = guard = AvalonResetGuard(p)
        m.submodules.memory = memory = AvalonMemoryModel(p, 2 * p.frame_words, self.timing)
        wiring.connect(m, self.dut.mem, guard.master)
        wiring.connect(m, guard.bus, memory.bus)
        m.d.comb += [guard.reset.eq(self.reset.valid), self.reset.ready.eq(1),
                     self.violations.eq(memory.violations), self.groups.eq(self.dut.groups),
                     self.level.eq(self.dut.level)]
        for name in ("pfv", "i"):
            wiring.connect(m, wiring.flipped(getattr(self, name)), getattr(self.dut, name))
        wiring.connect(m, self.dut.o, wiring.flipped(self.o))
        return m


@pytest.mark.parametrize("at", [40, 333, 517, 800, 1201])
def test_reset_at_any_cycle(volume, at):
    """A reset in the middle of a frame's writes and of the band's reads: the
    bus stays legal (held commands and cut bursts finished, stale read words
    swallowed), and the next frame and its group are served exactly."""
    late = at + 200
    case = band_case(SMALL, [volume[::-1].copy()], [np.concatenate([WINDOWS, BAD])])
    items = case.config.inputs
    first = pfv_items(SMALL, volume)                     # the frame the reset cuts
    case.config.inputs = ([("pfv", w) for w in first] + [("reset", 1, at)] +
                          [(port, w, late) for port, w, *_ in items])
    timing = MemoryTiming(wait=50, latency=7, spread=7, gap=30, seed=at)
    result = run_case(case, _ResetBench(SMALL, timing), "amaranth")
    assert_matches(case, result)
    assert result.input_cycles[len(first)] == at          # the reset came when asked
