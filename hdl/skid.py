"""A register slice with a registered `ready`: it cuts the combinational
ready chain between two pipelined blocks (each of whose `i.ready` follows its
`o.ready` through its stages), so that a stall is timed block by block.

Two registers, the output and a spare: an item arriving while the output is
held goes to the spare, and `i.ready` is "the spare is empty", a register.
Latency 1, one item per cycle, no bubble after a stall.
"""

from amaranth.hdl import Module, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

__all__ = ["SkidBuffer"]


class SkidBuffer(wiring.Component):
    """Items in, the same items out a cycle later, `i.ready` from a register.

    Members
    -------
    i : In(stream.Signature(layout))
    o : Out(stream.Signature(layout))
    """

    latency = 1

    def __init__(self, layout):
        super().__init__({"i": In(stream.Signature(layout)),
                          "o": Out(stream.Signature(layout))})

    def elaborate(self, platform):
        m = Module()
        spare, full = Signal.like(self.i.payload), Signal()
        m.d.comb += self.i.ready.eq(~full)
        with m.If(~self.o.valid | self.o.ready):
            with m.If(full):
                m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(spare), full.eq(0)]
            with m.Else():
                m.d.sync += [self.o.valid.eq(self.i.valid), self.o.payload.eq(self.i.payload)]
        with m.Elif(self.i.valid & ~full):
            m.d.sync += [spare.eq(self.i.payload), full.eq(1)]
        return m
