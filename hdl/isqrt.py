"""Integer square root: root = floor(sqrt(x)), exact = (root * root == x).

So ceil(sqrt(x)) = root + (1 - exact), the two roundings of docs/spec.md
section 4 (R = floor(sqrt(M^2 V)) for M >= 0, ceil for M < 0). Legal: a
radicand of 1 <= width <= 64 bits; the root has N = ceil(width / 2) bits.
Digit-by-digit (restoring) binary square root, one root bit per registered
stage, only subtractions, shifts and muxes: latency N cycles, one radicand
per cycle.
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal, unsigned
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out
from .layouts import isqrt_layout, radicand_layout, root_bits

__all__ = ["IntegerSqrt", "IsqrtSweep"]

MAX_WIDTH = 64


def _check_width(width):
    if not isinstance(width, int) or isinstance(width, bool) or not 1 <= width <= MAX_WIDTH:
        raise ValueError(f"width must be an integer in 1..{MAX_WIDTH}, not {width!r}")


class IntegerSqrt(wiring.Component):
    """Floor square root of each radicand, and whether it is exact.

    Stage k (k = 0..N-1) takes radicand bit pair N-1-k and decides root bit
    N-1-k: with the partial root r and remainder e so far, e' = 4e + pair and
    the bit is 1 iff e' >= 4r + 1 (then e' -= 4r + 1). All N stages advance
    together, whenever the output register is empty or taken.

    Parameters
    ----------
    width : int
        Bits of the radicand, 1..64.
    tag : shape
        What travels with each radicand to its result (default: nothing).

    Members
    -------
    i : In(stream.Signature(radicand_layout(width, tag)))
        The radicand x (the low `width` bits) and its tag.
    o : Out(stream.Signature(isqrt_layout(width, tag)))
        root = floor(sqrt(x)) (ceil(width / 2) bits) and exact = 1 iff
        root * root == x, and the tag; in the order the radicands were accepted.
    latency : int
        ceil(width / 2): a radicand accepted on cycle c is on `o` from
        cycle c + latency.
    """

    def __init__(self, *, width, tag=unsigned(0)):
        _check_width(width)
        self.width = width
        self.latency = self.latency_for(width)
        super().__init__({
            "i": In(stream.Signature(radicand_layout(width, tag))),
            "o": Out(stream.Signature(isqrt_layout(width, tag))),
        })

    @staticmethod
    def latency_for(width):
        """The latency of a `width`-bit IntegerSqrt: one stage per root bit."""
        return root_bits(width)

    def expected_cycles(self, n):
        """Cycles from the first of n >= 1 radicands offered to the last result
        taken, with no idle input and an always-ready output."""
        return n + self.latency

    def elaborate(self, platform):
        m = Module()
        stages = self.latency
        advance = ~self.o.valid | self.o.ready
        m.d.comb += self.i.ready.eq(advance)

        rest = Signal(2 * stages)                     # bit pairs still to take, top first
        m.d.comb += rest.eq(self.i.payload.x)
        valid, root, rem = self.i.valid, Const(0, 0), Const(0, 0)
        tag = self.i.payload.tag
        for k in range(stages):
            shifted = Cat(rest[-2:], rem)             # 4e + pair
            diff = shifted - Cat(Const(1, 2), root)   # - (4r + 1), signed
            bit = ~diff[-1]
            new_rem = Mux(bit, diff, shifted)[:k + 2]  # e' <= 2r', k + 2 bits
            new_root = Cat(bit, root)
            if k == stages - 1:
                break
            valid_k = Signal(name=f"valid{k}")
            root_k = Signal(k + 1, name=f"root{k}")
            rem_k = Signal(k + 2, name=f"rem{k}")
            rest_k = Signal(len(rest) - 2, name=f"rest{k}")
            tag_k = Signal.like(self.i.payload.tag, name=f"tag{k}")
            with m.If(advance):
                m.d.sync += [valid_k.eq(valid), root_k.eq(new_root), rem_k.eq(new_rem),
                             rest_k.eq(rest[:-2]), tag_k.eq(tag)]
            valid, root, rem, rest, tag = valid_k, root_k, rem_k, rest_k, tag_k

        with m.If(advance):
            m.d.sync += [self.o.valid.eq(valid), self.o.payload.root.eq(new_root),
                         self.o.payload.exact.eq(new_rem == 0), self.o.payload.tag.eq(tag)]
        return m


class IsqrtSweep(wiring.Component):
    """VERIFICATION AID, not part of the core: an exhaustive self-check.

    Feeds `dut` (default IntegerSqrt(width=width)) every radicand 0..2^width-1
    in order, one per cycle while it is ready, and checks every result against
    root^2 <= x < (root+1)^2 and exact == (root^2 == x) (one multiplier, a
    different method from the DUT's). For long runs (Verilator, a board).

    Members
    -------
    hold : In(1)
        1 = do not take a result this cycle (backpressure on the DUT).
    done : Out(1)
        All 2^width results have been checked.
    errors : Out(32)
        Results that failed the check (saturates at 2^32 - 1).
    checked : Out(width + 1)
        Results checked so far.
    """

    def __init__(self, *, width, dut=None):
        _check_width(width)             # before its IntegerSqrt is made
        self.dut = IntegerSqrt(width=width) if dut is None else dut
        self.width = width
        super().__init__({
            "hold": In(1),
            "done": Out(1),
            "errors": Out(32),
            "checked": Out(width + 1),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.dut = dut = self.dut
        total = 1 << self.width
        issued = Signal(self.width + 1)
        m.d.comb += [dut.i.valid.eq(issued < total), dut.i.payload.eq(issued)]
        with m.If(dut.i.valid & dut.i.ready):
            m.d.sync += issued.eq(issued + 1)

        x, root, exact = self.checked, dut.o.payload.root, dut.o.payload.exact
        square = root * root
        good = (square <= x) & (x < square + 2 * root + 1) & (exact == (square == x))
        m.d.comb += [dut.o.ready.eq(~self.hold), self.done.eq(x == total)]
        with m.If(dut.o.valid & dut.o.ready):
            m.d.sync += self.checked.eq(x + 1)
            with m.If(~good & (self.errors != 0xFFFF_FFFF)):
                m.d.sync += self.errors.eq(self.errors + 1)
        return m
