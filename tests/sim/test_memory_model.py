"""The Avalon-MM memory model of the benches (sim.memory_model): it serves a
correct master and counts every breach of the protocol as a violation."""

import pytest
from amaranth.sim import Simulator

from brfcore import CoreParams
from brfcore.sim.memory_model import AvalonMemoryModel, MemoryTiming


MODEL_P = CoreParams(max_width=8, max_height=8, num_fields=16, max_quadrant=4, band_lines=8,
                     mem_burst=4, mem_pending=2)          # 2-byte words: alignment is checked


def _drive(script, timing=MemoryTiming(wait=100, latency=3, spread=3, gap=50, seed=9)):
    """Run `script(ctx, bus)` (a master) against the memory model; (violations, read words)."""
    mem = AvalonMemoryModel(MODEL_P, 2 * MODEL_P.frame_words, timing)
    sim = Simulator(mem)
    sim.add_clock(1e-8)
    box = {"data": []}

    async def master(ctx):
        await script(ctx, mem.bus)
        for _ in range(200):                             # let the reads come back
            await ctx.tick()
        box["violations"] = ctx.get(mem.violations)

    async def collect(ctx):
        async for _, _, valid, data in ctx.tick().sample(mem.bus.readdatavalid, mem.bus.readdata):
            if valid:
                box["data"].append(data)

    sim.add_testbench(master)
    sim.add_testbench(collect, background=True)
    sim.run()
    return box["violations"], box["data"]


async def _command(ctx, bus, *, read=0, write=0, address=0, count=1, data=0, change=None):
    """One command (or write beat) held until taken; `change` is applied after one
    cycle under waitrequest (a rule breach)."""
    ctx.set(bus.read, read), ctx.set(bus.write, write), ctx.set(bus.address, address)
    ctx.set(bus.burstcount, count), ctx.set(bus.writedata, data)
    waited = False
    while True:
        _, _, wait = await ctx.tick().sample(bus.waitrequest)
        if not wait:
            break
        if change and not waited:
            change(ctx, bus)
            waited = True
    ctx.set(bus.read, 0), ctx.set(bus.write, 0)


def _good_master(breach=None):
    async def script(ctx, bus):
        for word in range(8):                            # two write bursts of 4
            if word % 4 == 0:
                address = 2 * word
            await _command(ctx, bus, write=1, address=address, count=4, data=100 + word,
                           change=breach if breach and word == 5 else None)
        await _command(ctx, bus, read=1, address=0, count=4)
        await _command(ctx, bus, read=1, address=8, count=3)
    return script


def test_memory_model_correct_master_reads_back():
    assert _drive(_good_master()) == (0, [100, 101, 102, 103, 104, 105, 106])


@pytest.mark.parametrize("breach", [
    lambda ctx, bus: ctx.set(bus.writedata, 7),          # write beat changed under waitrequest
    lambda ctx, bus: ctx.set(bus.write, 0),              # write dropped under waitrequest
    lambda ctx, bus: ctx.set(bus.address, 12),           # address moved within a burst
], ids=["data", "drop", "address"])
def test_memory_model_catches_a_breach(breach):
    violations, _ = _drive(_good_master(breach), MemoryTiming(wait=255, latency=3, seed=9))
    assert violations >= 1


@pytest.mark.parametrize("bad", [dict(count=0), dict(count=5), dict(address=3),
                                 dict(read=1, write=1)], ids=["count0", "count5", "misaligned",
                                                              "read_and_write"])
def test_memory_model_catches_a_bad_command(bad):
    async def script(ctx, bus):
        await _command(ctx, bus, **{"read": 1, "address": 0, "count": 1, **bad})
    violations, _ = _drive(script, MemoryTiming(latency=3, seed=9))
    assert violations >= 1


def test_memory_model_catches_a_read_inside_a_write_burst():
    async def script(ctx, bus):
        await _command(ctx, bus, write=1, address=0, count=4, data=1)
        await _command(ctx, bus, read=1, address=0, count=1)
    violations, _ = _drive(script, MemoryTiming(latency=3, seed=9))
    assert violations >= 1


def test_memory_model_flags_a_write_into_a_pending_read():
    """Avalon-MM: commands take effect in order; a read accepted before a write
    must return the old data. The model answers from its store as it is when it
    answers, so it counts such a write as a violation instead of hiding it."""
    async def script(ctx, bus):
        await _command(ctx, bus, write=1, address=0, count=1, data=11)
        await _command(ctx, bus, read=1, address=0, count=1)
        await _command(ctx, bus, write=1, address=0, count=1, data=22)
    violations, _ = _drive(script, MemoryTiming(latency=8, seed=9))
    assert violations == 1
