# amaranth: UnusedElaboratable=no
# (Amaranth's linter directive: the tests of refused arguments leave half-made blocks)
"""The pipelined integer square root, bit-exact against math.isqrt."""

import math
import random

import pytest
from amaranth.back import rtlil
from amaranth.hdl import Module
from amaranth.lib import wiring
from amaranth.sim import Simulator

from brfcore import CoreParams
from brfcore.hdl.isqrt import IntegerSqrt, IsqrtSweep
from brfcore.hdl.layouts import isqrt_layout, pack
from brfcore.sim.engine import BenchConfig
from brfcore.sim.pysim import simulate_amaranth


def reference(x):
    root = math.isqrt(x)
    return root, int(root * root == x)


def run(dut, values, *, idle=0.0, backpressure=0.0, seed=0):
    """(BenchResult, the (root, exact) results) of `dut` on `values`."""
    config = BenchConfig(inputs=[("i", x) for x in values], outputs={"o": len(values)},
                         idle=idle, backpressure=backpressure, seed=seed,
                         max_cycles=10 * len(values) + 200)
    result = simulate_amaranth(dut, config)
    layout = isqrt_layout(dut.width)
    got = [(int(r.root), int(r.exact)) for r in map(layout.from_bits, result.outputs["o"])]
    return result, got


def assert_isqrt(width, values, **kwargs):
    """Every result of IntegerSqrt(width=width) equals math.isqrt and its
    exactness, and the stream rules held; returns (the component, BenchResult)."""
    dut = IntegerSqrt(width=width)
    result, got = run(dut, values, **kwargs)
    expected = [reference(x) for x in values]
    bad = [i for i, (g, e) in enumerate(zip(got, expected)) if g != e]
    bad += list(range(len(got), len(expected)))
    report = "\n".join(f"  x = {values[i]}: expected (root, exact) {expected[i]}, got "
                       f"{got[i] if i < len(got) else None}" for i in bad[:10])
    assert not bad, f"{len(bad)} wrong results of {len(values)} (width {width}):\n{report}"
    assert result.extra == {"o": 0}
    assert result.violations == [], result.violations
    return dut, result


def edge_values(width, rng, count):
    """0, 1, 2, the top, 2^(w-1), the squares k^2 with k^2 - 1, k^2 + 1 and
    (k+1)^2 - 1 for small k, the top nine k and random k, and `count` random
    radicands."""
    top = (1 << width) - 1
    kmax = math.isqrt(top)
    ks = {1, 2, 3, (kmax + 1) // 2, *range(max(1, kmax - 8), kmax + 1)}
    ks |= {rng.randint(1, kmax) for _ in range(20)}
    values = {0, 1, 2, 3, top, top - 1, 1 << (width - 1)}
    for k in ks:
        values |= {k * k - 1, k * k, k * k + 1, k * k + 2 * k}     # (k+1)^2 - 1 too
    values = sorted(v for v in values if 0 <= v <= top)
    return values + [rng.getrandbits(width) for _ in range(count)]


@pytest.mark.parametrize("width", range(1, 13))
def test_exhaustive(width):
    assert_isqrt(width, list(range(1 << width)))


@pytest.mark.parametrize("width, seed", [(7, 3), (11, 5), (12, 1)])
def test_exhaustive_with_idle_and_backpressure(width, seed):
    assert_isqrt(width, list(range(1 << width)), idle=0.3, backpressure=0.3, seed=seed)


@pytest.mark.parametrize("width", [26, 52, 64])
def test_wide(width):
    rng = random.Random(width)
    values = edge_values(width, rng, 400)
    assert_isqrt(width, values)
    rng.shuffle(values)
    assert_isqrt(width, values, idle=0.3, backpressure=0.5, seed=width)


@pytest.mark.parametrize("width", [1, 2, 5, CoreParams().radicand_bits, 64])
def test_cycle_model(width):
    """No idle, always-ready output: one radicand per cycle, latency ceil(width/2)."""
    rng = random.Random(width)
    values = [rng.getrandbits(width) for _ in range(40)]
    n = len(values)
    dut, result = assert_isqrt(width, values)
    assert dut.latency == (width + 1) // 2
    if width == 26:                                   # the default radicand
        assert dut.latency == 13
    assert result.input_cycles == list(range(n))
    assert result.output_cycles["o"] == [j + dut.latency for j in range(n)]
    assert result.cycles == dut.expected_cycles(n) == n + dut.latency


@pytest.mark.parametrize("width", [26, 64])
def test_no_multiplier(width):
    assert "$mul" not in rtlil.convert(IntegerSqrt(width=width), name="isqrt")


@pytest.mark.parametrize("width", [0, 65, -1, 2.5, "8", True])
def test_invalid_width(width):
    with pytest.raises(ValueError, match=rf"width must be an integer in 1\.\.64, not "
                                         rf"{repr(width).replace('.', '[.]')}"):
        IntegerSqrt(width=width)
    with pytest.raises(ValueError, match="width must be an integer in 1..64"):
        IsqrtSweep(width=width)


class OneWrongResult(IntegerSqrt):
    """IntegerSqrt with one corrupted result, for x = 17^2: its exact flag
    cleared, or its root one too large."""

    def __init__(self, *, width, corrupt):
        self.corrupt = corrupt
        super().__init__(width=width)

    def elaborate(self, platform):
        m = Module()
        m.submodules.good = good = IntegerSqrt(width=self.width)
        wiring.connect(m, wiring.flipped(self.i), good.i)
        m.d.comb += [self.o.valid.eq(good.o.valid), good.o.ready.eq(self.o.ready),
                     self.o.payload.eq(good.o.payload)]
        with m.If((good.o.payload.root == 17) & good.o.payload.exact):
            if self.corrupt == "exact":
                m.d.comb += self.o.payload.exact.eq(0)
            else:
                m.d.comb += self.o.payload.root.eq(18)
        return m


def sweep(width, dut=None, *, hold=0.0, seed=0):
    """(done, errors, checked, cycles, DUT latency) of an IsqrtSweep run to its end."""
    top = IsqrtSweep(width=width, dut=dut)
    sim = Simulator(top)
    sim.add_clock(10e-9)
    box = {}

    async def bench(ctx):
        rng = random.Random(seed)
        for cycle in range(10 * (1 << width) + 100):
            if ctx.get(top.done):
                break
            ctx.set(top.hold, rng.random() < hold)
            await ctx.tick()
        box["end"] = ctx.get(top.done), ctx.get(top.errors), ctx.get(top.checked), cycle

    sim.add_testbench(bench)
    sim.run()
    return (*box["end"], top.dut.latency)


@pytest.mark.parametrize("hold", [0.0, 0.4])
def test_sweep_passes(hold):
    done, errors, checked, cycles, latency = sweep(10, hold=hold, seed=2)
    assert (done, errors, checked) == (1, 0, 1 << 10)
    if not hold:
        assert cycles == (1 << 10) + latency


@pytest.mark.parametrize("corrupt", ["exact", "root"])
def test_sweep_catches_a_bug(corrupt):
    done, errors, checked, _, _ = sweep(10, OneWrongResult(width=10, corrupt=corrupt))
    assert (done, errors, checked) == (1, 1, 1 << 10)


def test_tag_travels_with_its_radicand():
    from amaranth.hdl import unsigned
    from brfcore.hdl.isqrt import isqrt_layout, radicand_layout
    rng = random.Random(3)
    xs = [rng.randrange(1 << 20) for _ in range(200)]
    tags = [rng.randrange(1 << 9) for _ in xs]
    lin, lout = radicand_layout(20, unsigned(9)), isqrt_layout(20, unsigned(9))
    config = BenchConfig(
        inputs=[("i", pack(lin, {"x": x, "tag": t})) for x, t in zip(xs, tags)],
        outputs={"o": len(xs)}, idle=0.3, backpressure=0.3, seed=4)
    result = simulate_amaranth(IntegerSqrt(width=20, tag=unsigned(9)), config)
    want = [pack(lout, {"root": math.isqrt(x), "exact": int(math.isqrt(x) ** 2 == x),
                        "tag": t}) for x, t in zip(xs, tags)]
    assert result.outputs["o"] == want


@pytest.mark.full
def test_exhaustive_sweep_of_the_default_radicand_on_verilator():
    """Every 26-bit radicand (CoreParams().radicand_bits), checked in hardware."""
    from brfcore import CoreParams
    from brfcore.sim.cocotb_run import simulate_verilog
    width = CoreParams().radicand_bits
    config = BenchConfig(inputs=[], outputs={}, until="done", constants={"hold": 0},
                         max_cycles=(1 << width) + 100, probes=["errors", "checked"])
    result = simulate_verilog(IsqrtSweep(width=width), config, "verilator")
    assert result.probes == {"errors": 0, "checked": 1 << width}
