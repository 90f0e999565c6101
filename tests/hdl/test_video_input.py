# amaranth: UnusedElaboratable=no
# (Amaranth's linter directive: the tests of refused arguments leave half-made blocks)
"""Avalon-ST Video sink against model.avalon_video, in two unrelated clock domains."""

from dataclasses import dataclass, field

import numpy as np
import pytest
from amaranth.hdl import Elaboratable, Module
from amaranth.lib import wiring
from amaranth.sim import Simulator

from brfcore import CoreParams
from brfcore.hdl.take_patch import TakePatch
from brfcore.hdl.video_input import VideoInput
from brfcore.model.avalon_video import (Beat, control_packet, sink_events, user_packet,
                                        video_packet)
from brfcore.model.video import VideoError, frame_events, take_patch_items

SMALL = CoreParams(max_width=40, max_height=24)
PIXEL_HZ, CORE_HZ = 20e6, 33e6


@dataclass
class Run:
    accepted: list = field(default_factory=list)    # beats the sink took
    events: list = field(default_factory=list)      # (pixel, sof, eol, eof) out
    stalls: int = 0                                 # beats offered while not ready
    status: dict = field(default_factory=dict)
    sent: list = field(default_factory=list)        # core cycle of each accepted beat
    arrivals: list = field(default_factory=list)    # core cycle of each output transfer
    items: list = field(default_factory=list)       # TakePatch items when chained


class _Chain(Elaboratable):
    """VideoInput into TakePatch, as the core will wire them."""

    def __init__(self, params, **kw):
        self.video, self.take = VideoInput(params, **kw), TakePatch(params)

    def elaborate(self, platform):
        m = Module()
        m.submodules.video, m.submodules.take = self.video, self.take
        wiring.connect(m, self.video.o, self.take.i)
        return m


def run_sink(params, beats, *, frame=(0, 0), force=False, idle=0.0, backpressure=0.0,
             reckless=False, seed=0, fifo_depth=17, chain=False):
    """Drive `beats` into a VideoInput (pixel domain) with random idle, take its
    output (sync domain) with random backpressure. `reckless`: the source
    ignores ready, a beat not taken is lost."""
    top = _Chain(params, fifo_depth=fifo_depth) if chain else VideoInput(params,
                                                                          fifo_depth=fifo_depth)
    dut = top.video if chain else top
    sim = Simulator(top)
    sim.add_clock(1 / PIXEL_HZ, domain="pixel")
    sim.add_clock(1 / CORE_HZ)
    src_rng, sink_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1000)
    run, clock = Run(), {"core": 0, "done": False}

    async def source(ctx):
        await ctx.tick("pixel").repeat(10)                    # the frame register arrives
        for beat in beats:
            while src_rng.random() < idle:
                await ctx.tick("pixel")
            ctx.set(dut.i.valid, 1)
            ctx.set(dut.i.data, beat.data)
            ctx.set(dut.i.startofpacket, beat.sop)
            ctx.set(dut.i.endofpacket, beat.eop)
            while True:
                ready = ctx.get(dut.i.ready)
                await ctx.tick("pixel")
                if ready:
                    run.accepted.append(beat)
                    run.sent.append(clock["core"])
                    break
                run.stalls += 1
                if reckless:
                    break
            ctx.set(dut.i.valid, 0)
        clock["done"] = True

    async def sink(ctx):
        ctx.set(dut.frame.width, frame[0])
        ctx.set(dut.frame.height, frame[1])
        ctx.set(dut.frame.force, force)
        out = top.take.o if chain else dut.o
        quiet = 0
        while not (clock["done"] and quiet > 40):
            ready = sink_rng.random() >= backpressure
            ctx.set(out.ready, ready)
            valid = ctx.get(out.valid)
            if valid and ready:
                run.arrivals.append(clock["core"])
                p = ctx.get(out.payload)
                if chain:
                    t = p.tag
                    run.items.append((t.row, t.col, bool(t.first), bool(t.last),
                                      bool(t.border), bool(t.error), tuple(p.patch)))
                else:
                    run.events.append((p.pixel, bool(p.sof), bool(p.eol), bool(p.eof)))
            quiet = 0 if valid else quiet + 1
            await ctx.tick()
            clock["core"] += 1
        await ctx.tick().repeat(20)                             # the status handshake
        status = top.take.status if chain else dut.status
        run.status = {name: ctx.get(getattr(status, name)) for name in status.signature.members}

    sim.add_testbench(source)
    sim.add_testbench(sink)
    sim.run()
    return run


def expect(run, params, **kw):
    """The sink's output and status equal the model's on the beats it took."""
    events, counters = sink_events(run.accepted, params, **kw)
    bad = [(n, got, want) for n, (got, want) in enumerate(zip(run.events, events))
           if got != want]
    assert not bad and len(run.events) == len(events), (
        f"{len(bad)} mismatches, first {bad[:3]}; {len(run.events)} events, "
        f"expected {len(events)}")
    for name in ("width", "height", "interlace", "control", "mismatches", "skipped"):
        assert run.status[name] == getattr(counters, name), name
    assert run.status["overflow"] == run.stalls
    return events, counters


def _frames(rng, *shapes):
    return [rng.integers(0, 256, shape) for shape in shapes]


@pytest.mark.parametrize("idle, backpressure", [(0.0, 0.0), (0.3, 0.3), (0.0, 0.8)])
def test_frames_back_to_back_of_different_sizes(idle, backpressure):
    a, b, c = _frames(np.random.default_rng(3), (6, 16), (5, 9), (4, 20))
    beats = (control_packet(16, 6) + video_packet(a) + control_packet(9, 5, upper=0xA)
             + video_packet(b) + user_packet(3, [1, 2, 3]) + video_packet(b)
             + control_packet(20, 4) + video_packet(c))
    run = run_sink(SMALL, beats, idle=idle, backpressure=backpressure, seed=7, fifo_depth=5)
    events, counters = expect(run, SMALL)
    assert events == [e for f in (a, b, b, c) for e in frame_events(f)]
    assert (counters.width, counters.height, counters.mismatches, counters.skipped) == (20, 4, 0, 1)
    if backpressure > 0.5:
        assert run.stalls > 0, "the FIFO never filled: backpressure was not exercised"


def test_register_size_without_control_packet_and_with_force():
    a, b = _frames(np.random.default_rng(4), (4, 10), (5, 10))
    beats = video_packet(a) + control_packet(5, 8) + video_packet(b)
    run = run_sink(SMALL, beats, frame=(10, 4), force=True, idle=0.2, seed=1)
    events, counters = expect(run, SMALL, register=(10, 4), force=True)
    assert events == frame_events(a) + frame_events(b)
    assert counters.mismatches == 1 and counters.control           # b has 5 rows, not 4


def test_malformed_packets_are_marked_for_take_patch():
    rng = np.random.default_rng(5)
    good, other = _frames(rng, (6, 12), (5, 8))
    mid_line = video_packet(good)[:-5]
    mid_line[-1] = Beat(mid_line[-1].data, eop=True)            # ends at column 6 of row 5
    at_line = video_packet(good)[:-12]
    at_line[-1] = Beat(at_line[-1].data, eop=True)               # 5 rows of 12
    cut = video_packet(good)[:30]                                # no endofpacket at all
    long_ = video_packet(np.vstack([good, good[:1]]))            # 7 rows of 12
    beats = (control_packet(12, 6) + mid_line + video_packet(good) + at_line + cut
             + long_ + control_packet(8, 5) + video_packet(other))
    run = run_sink(SMALL, beats, idle=0.2, backpressure=0.3, seed=3)
    events, counters = expect(run, SMALL)
    assert counters.mismatches == 4
    items, frames, errors, last = take_patch_items(events, SMALL)
    assert errors == 2 and frames == 4                           # SHORT_LINE, EARLY_SOF
    assert items[-1].last and not items[-1].error                # the last frame is clean


def test_source_ignoring_ready_loses_pixels_counted_in_overflow():
    a, b = _frames(np.random.default_rng(6), (8, 16), (6, 12))
    beats = control_packet(16, 8) + video_packet(a) + control_packet(12, 6) + video_packet(b)
    run = run_sink(SMALL, beats, backpressure=0.7, reckless=True, seed=2, fifo_depth=3)
    assert run.stalls > 0
    expect(run, SMALL)                                           # overflow == lost beats


def test_chained_into_take_patch_truncated_frame_flagged_next_served():
    rng = np.random.default_rng(8)
    good = _frames(rng, (6, 10))[0]
    short = video_packet(good)[:-3]
    short[-1] = Beat(short[-1].data, eop=True)
    beats = control_packet(10, 6) + short + video_packet(good)
    run = run_sink(SMALL, beats, idle=0.2, backpressure=0.2, seed=4, chain=True)
    events, _ = sink_events(run.accepted, SMALL)
    items, frames, errors, last = take_patch_items(events, SMALL)
    want = [(i.row, i.col, i.first, i.last, i.border, i.error, i.patch) for i in items]
    assert run.items == want
    assert (run.status["frames"], run.status["errors"], run.status["last_error"]) == (
        1, 1, VideoError.SHORT_LINE)


def test_latency_is_a_few_core_cycles():
    beats = control_packet(4, 4) + video_packet(np.arange(16).reshape(4, 4))
    run = run_sink(SMALL, beats, idle=0.9, seed=9)               # one pixel at a time
    expect(run, SMALL)
    latencies = [got - sent for got, sent in zip(run.arrivals, run.sent[-16:])]
    assert len(latencies) == 16 and max(latencies) <= 5, latencies


@pytest.mark.parametrize("kw, error, message", [
    ({"params": CoreParams(pixel_bits=3)}, ValueError, "pixel_bits = 3 is out of range"),
    ({"fifo_depth": 1}, ValueError, "fifo_depth = 1 is out of range: allowed 2 or more"),
    ({"fifo_depth": "8"}, TypeError, "fifo_depth must be an integer, not '8'"),
])
def test_parameter_errors(kw, error, message):
    params = kw.pop("params", SMALL)
    with pytest.raises(error, match=message):
        VideoInput(params, **kw)


def test_control_packet_nibbles_follow_the_user_guide():
    beats = control_packet(0x1234, 0x5678, 0xA)
    assert [b.data for b in beats] == [15, 1, 2, 3, 4, 5, 6, 7, 8, 0xA]
    assert beats[0].sop and beats[-1].eop and not any(b.eop for b in beats[:-1])
    _, counters = sink_events(beats, SMALL)
    assert (counters.width, counters.height, counters.interlace) == (0x1234, 0x5678, 0xA)
