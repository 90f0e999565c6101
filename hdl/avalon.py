"""Avalon-MM master ports to the external memory, and an arbiter of two of them.

The signals are those of Intel's Avalon Interface Specifications, section 3
(Avalon-MM): byte `address`, `burstcount` (1..mem_burst words), `read`,
`write`, `writedata`; the slave answers with `waitrequest`, `readdata` and
`readdatavalid`. A command (read, or the first beat of a write burst) and
every write beat are transferred on a cycle without `waitrequest`; a read
burst's words come back in order, one per `readdatavalid`, any number of
cycles later, and the master always takes them. The master holds `address`
and `burstcount` through a write burst. The data bus carries one PFV per word
(CoreParams.mem_data_bits).
"""

from amaranth.hdl import Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

__all__ = ["avalon_master_signature", "AvalonArbiter"]


def avalon_master_signature(params, *, read=True, write=True):
    """An Avalon-MM master port (the master's view); read- or write-only subsets."""
    members = {
        "address": Out(32),
        "burstcount": Out(params.burst_bits),
        "waitrequest": In(1),
    }
    if read:
        members |= {"read": Out(1), "readdata": In(params.mem_data_bits),
                    "readdatavalid": In(1)}
    if write:
        members |= {"write": Out(1), "writedata": Out(params.mem_data_bits)}
    return wiring.Signature(members)


class AvalonArbiter(wiring.Component):
    """A write-only and a read-only master onto one Avalon-MM master port.

    Commands alternate when both wait; a command held by waitrequest keeps the
    port, and so does a write burst until its last beat. Read data goes to the reader. One port, so that the memory sees
    the writes and reads in the order they were granted (a line is read only
    after its writes have been transferred).

    Members
    -------
    writer : In(avalon_master_signature(params, read=False))
    reader : In(avalon_master_signature(params, write=False))
    bus : Out(avalon_master_signature(params))
    """

    def __init__(self, params):
        self.params = params
        super().__init__({
            "writer": In(avalon_master_signature(params, read=False)),
            "reader": In(avalon_master_signature(params, write=False)),
            "bus": Out(avalon_master_signature(params)),
        })

    def elaborate(self, platform):
        m = Module()
        w, r, bus = self.writer, self.reader, self.bus
        beats_left = Signal(self.params.burst_bits)      # of a write burst under way
        reader_next = Signal()                           # the reader goes first on a tie
        held = Signal()                                  # a command waits: keep the grant
        granted_write = Signal()
        grant_write = Signal()
        m.d.comb += grant_write.eq(Mux(held, granted_write, (beats_left != 0) |
                                       (w.write & ~(r.read & reader_next))))
        m.d.sync += [held.eq((bus.read | bus.write) & bus.waitrequest),
                     granted_write.eq(grant_write)]
        m.d.comb += [r.readdata.eq(bus.readdata), r.readdatavalid.eq(bus.readdatavalid),
                     w.waitrequest.eq(1), r.waitrequest.eq(1)]
        with m.If(grant_write):
            m.d.comb += [bus.address.eq(w.address), bus.burstcount.eq(w.burstcount),
                         bus.write.eq(w.write), bus.writedata.eq(w.writedata),
                         w.waitrequest.eq(bus.waitrequest)]
            with m.If(w.write & ~bus.waitrequest):
                with m.If(beats_left == 0):
                    m.d.sync += [beats_left.eq(w.burstcount - 1), reader_next.eq(1)]
                with m.Else():
                    m.d.sync += beats_left.eq(beats_left - 1)
        with m.Else():
            m.d.comb += [bus.address.eq(r.address), bus.burstcount.eq(r.burstcount),
                         bus.read.eq(r.read), r.waitrequest.eq(bus.waitrequest)]
            with m.If(r.read & ~bus.waitrequest):
                m.d.sync += reader_next.eq(0)
        return m
