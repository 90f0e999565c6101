"""PairedRam: two neighbouring words a cycle from one copy, as two ports of one memory."""

import numpy as np
import pytest
from amaranth.sim import Simulator

from brfcore.hdl.pair_ram import PairedRam


def _run(depth, width, cycles, seed, init=None):
    """Random writes and pair reads; returns [(expected, got)] of each enabled read."""
    rng = np.random.default_rng(seed)
    dut = PairedRam(depth, width, init=init)
    contents = list(init or []) + [0] * (depth - len(init or []))
    checks = []

    async def bench(ctx):
        for _ in range(cycles):
            write = rng.random() < 0.5
            waddr, wdata = int(rng.integers(depth)), int(rng.integers(1 << width))
            read = rng.random() < 0.7
            a = int(rng.integers(depth))
            both = read and a + 1 < depth and rng.random() < 0.8
            ctx.set(dut.wr.en, write)
            ctx.set(dut.wr.addr, waddr)
            ctx.set(dut.wr.data, wdata)
            ctx.set(dut.rd0.en, read)
            ctx.set(dut.rd0.addr, a)
            ctx.set(dut.rd1.en, both)
            ctx.set(dut.rd1.addr, a + 1 if a + 1 < depth else 0)
            expected = (contents[a] if read else None,
                        contents[a + 1] if both else None)
            await ctx.tick()
            if write:
                contents[waddr] = wdata
            got = (ctx.get(dut.rd0.data), ctx.get(dut.rd1.data))
            for want, have in zip(expected, got):
                if want is not None:
                    checks.append((want, have))

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return checks


@pytest.mark.parametrize("depth", [2, 7, 16])
def test_reads_match_one_memory(depth):
    checks = _run(depth, 12, 400, seed=depth)
    assert len(checks) > 200
    assert [w for w, _ in checks] == [g for _, g in checks]


def test_init_is_split_between_banks():
    init = list(range(100, 111))
    checks = _run(11, 8, 300, seed=3, init=init)
    assert [w for w, _ in checks] == [g for _, g in checks]


def test_illegal_sizes_raise():
    with pytest.raises(ValueError, match="allowed depth >= 2"):
        PairedRam(1, 8)
