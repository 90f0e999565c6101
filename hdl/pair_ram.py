"""A PFV RAM read two neighbouring words per cycle, with one copy of the data.

Words at even addresses sit in one bank, odd addresses in the other; each bank
has one write and one read port (a simple dual-port block RAM, so synthesis
neither duplicates the data nor needs a true dual port for it). Read port rd0
reads word a, rd1 word a + 1, both one cycle after addr/en, as two ports of
one memory would. Contract: whenever rd1.en, also rd0.en and rd1.addr =
rd0.addr + 1 (QuadrantSummer reads pixels c and c + 1 of a line). A port
whose en is low holds no defined word. One write per cycle at any address.
Legal: depth >= 2, width >= 1.
"""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

__all__ = ["PairedRam"]


def _read_signature(depth, width):
    return wiring.Signature({"addr": In(range(depth)), "en": In(1), "data": Out(width)})


def _write_signature(depth, width):
    return wiring.Signature({"addr": In(range(depth)), "en": In(1), "data": In(width)})


class PairedRam(wiring.Component):
    """Members: wr (addr, data, en), rd0 and rd1 (addr, en in; data out)."""

    def __init__(self, depth, width, init=None):
        if depth < 2 or width < 1:
            raise ValueError(f"PairedRam depth {depth}, width {width}: allowed depth >= 2, "
                             f"width >= 1")
        self.depth, self.width, self._init = depth, width, list(init or [])
        super().__init__({"wr": Out(_write_signature(depth, width)),
                          "rd0": Out(_read_signature(depth, width)),
                          "rd1": Out(_read_signature(depth, width))})

    def elaborate(self, platform):
        m = Module()
        banks = []
        for parity in (0, 1):
            bank = Memory(shape=unsigned(self.width), depth=(self.depth + 1 - parity) // 2,
                          init=self._init[parity::2])
            m.submodules[f"bank{parity}"] = bank
            banks.append((bank.write_port(), bank.read_port()))

        for parity, (wr, _) in enumerate(banks):
            m.d.comb += [wr.addr.eq(self.wr.addr >> 1), wr.data.eq(self.wr.data),
                         wr.en.eq(self.wr.en & (self.wr.addr[0] == parity))]

        odd_first = self.rd0.addr[0]                   # rd0 reads the odd bank
        (_, even), (_, odd) = banks
        m.d.comb += [even.addr.eq(Mux(odd_first, self.rd1.addr, self.rd0.addr) >> 1),
                     even.en.eq(Mux(odd_first, self.rd1.en, self.rd0.en)),
                     odd.addr.eq(Mux(odd_first, self.rd0.addr, self.rd1.addr) >> 1),
                     odd.en.eq(Mux(odd_first, self.rd0.en, self.rd1.en))]
        swapped = Signal()
        with m.If(self.rd0.en):
            m.d.sync += swapped.eq(odd_first)
        m.d.comb += [self.rd0.data.eq(Mux(swapped, odd.data, even.data)),
                     self.rd1.data.eq(Mux(swapped, even.data, odd.data))]
        return m
