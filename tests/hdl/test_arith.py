"""Arithmetic helpers: the bit-plane counter of the summer, against numpy."""

import numpy as np
import pytest
from amaranth.hdl import Module, Signal
from amaranth.sim import Simulator

from brfcore.hdl.arith import column_counts


@pytest.mark.parametrize("count, width", [(1, 5), (2, 7), (3, 4), (16, 13), (33, 3)])
def test_column_counts(count, width):
    m = Module()
    vectors = [Signal(width, name=f"v{n}") for n in range(count)]
    counts = column_counts(m, vectors)
    assert len(counts) == width
    outs = [Signal(len(c), name=f"c{j}") for j, c in enumerate(counts)]
    m.d.comb += [o.eq(c) for o, c in zip(outs, counts)]
    rng = np.random.default_rng(count * width)
    bits = rng.integers(0, 2, (40, count, width))
    bits[0], bits[1] = 0, 1                                      # none set, all set
    got = []

    async def bench(ctx):
        for sample in bits:
            for v, row in zip(vectors, sample):
                ctx.set(v, int("".join(map(str, row[::-1])), 2))
            await ctx.delay(1e-6)
            got.append([ctx.get(o) for o in outs])

    sim = Simulator(m)
    sim.add_testbench(bench)
    sim.run()
    assert np.array_equal(np.array(got), bits.sum(axis=1))
    assert all(len(c) == count.bit_length() for c in counts)
