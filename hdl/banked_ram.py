"""A PFV RAM read `lanes` neighbouring words per cycle, with one copy of the data.

Word a sits in bank a mod lanes (lanes a power of two), at a // lanes; each
bank has one write and one read port (a simple dual-port block RAM, so
synthesis neither duplicates the data nor needs a true dual port). A read of
`count` words from `addr` (count 0: no read) brings, one cycle later, the
words addr .. addr + count - 1 in bank order: word a in data[a mod lanes],
with mask bit a mod lanes set; the other lanes hold no defined word. The
words read must lie below depth. One write per cycle at any address.
Consumers that only add the words up (QuadrantSummer) need no reordering.
Legal: depth >= 1, width >= 1, lanes a power of two 1..64.
"""

from amaranth.hdl import Module, Signal, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

__all__ = ["BankedRam", "banked_read_signature", "ram_write_signature"]


def banked_read_signature(depth, width, lanes):
    """The reader's side: addr and count out, data and mask in."""
    return wiring.Signature({"addr": Out(range(depth)), "count": Out(range(lanes + 1)),
                             "data": In(data.ArrayLayout(unsigned(width), lanes)),
                             "mask": In(lanes)})


def ram_write_signature(depth, width):
    """The writer's side: addr, data and en out."""
    return wiring.Signature({"addr": Out(range(depth)), "data": Out(width), "en": Out(1)})


class BankedRam(wiring.Component):
    """Members: wr (In(ram_write_signature)), rd (In(banked_read_signature))."""

    def __init__(self, depth, width, lanes, init=None):
        if depth < 1 or width < 1 or not 1 <= lanes <= 64 or lanes & (lanes - 1):
            raise ValueError(f"BankedRam depth {depth}, width {width}, lanes {lanes}: allowed "
                             f"depth >= 1, width >= 1, lanes a power of two 1..64")
        self.depth, self.width, self.lanes = depth, width, lanes
        self._init = list(init or [])
        super().__init__({"wr": In(ram_write_signature(depth, width)),
                          "rd": In(banked_read_signature(depth, width, lanes))})

    def elaborate(self, platform):
        m = Module()
        n, shift = self.lanes, self.lanes.bit_length() - 1
        lane_of = (lambda a: a[:shift]) if shift else (lambda a: 0)
        rd, wr = self.rd, self.wr
        mask = Signal(n)
        for b in range(n):
            bank = Memory(shape=unsigned(self.width), depth=max(1, (self.depth - b + n - 1) // n),
                          init=self._init[b::n])
            m.submodules[f"bank{b}"] = bank
            write, read = bank.write_port(), bank.read_port()
            m.d.comb += [write.addr.eq(wr.addr >> shift), write.data.eq(wr.data),
                         write.en.eq(wr.en & (lane_of(wr.addr) == b))]
            offset = Signal(range(n), name=f"offset{b}")      # word addr + offset is in bank b
            m.d.comb += offset.eq(b - lane_of(rd.addr))
            wanted = offset < rd.count
            m.d.comb += [read.addr.eq((rd.addr + offset) >> shift), read.en.eq(wanted),
                         rd.data[b].eq(read.data)]
            m.d.sync += mask[b].eq(wanted)
        m.d.comb += rd.mask.eq(mask)
        return m
