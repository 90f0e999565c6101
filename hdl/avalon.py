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

__all__ = ["avalon_master_signature", "AvalonArbiter", "AvalonResetGuard"]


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


class AvalonResetGuard(wiring.Component):
    """Keeps the external bus legal across a reset of the master behind it.

    A master reset in mid-transaction would drop a command held by
    waitrequest, leave a write burst short and send read words to a master
    that no longer expects them. The guard, outside that reset, replays such
    a command itself (a cut write burst is finished with zeros: the frame it
    belongs to is dropped anyway), holding the master with waitrequest
    meanwhile, and swallows the read words of every read accepted before the
    reset. `reset` is high on the cycle the master's reset is applied.

    Members
    -------
    master : In(avalon_master_signature(params))
    bus : Out(avalon_master_signature(params))
    reset : In(1)
    """

    def __init__(self, params):
        self.params = params
        super().__init__({
            "master": In(avalon_master_signature(params)),
            "bus": Out(avalon_master_signature(params)),
            "reset": In(1),
        })

    def elaborate(self, platform):
        m = Module()
        p, up, bus = self.params, self.master, self.bus
        beats_left = Signal(p.burst_bits)          # of the write burst under way
        owed = Signal(range(p.mem_burst * (4 * p.mem_pending + 2) + 1))   # read words due
        stale = Signal.like(owed)                  # ... of which nobody expects these
        address, count = Signal(32), Signal(p.burst_bits)   # the command of the moment
        replay_write, replay_read = Signal(), Signal()
        replay = replay_write | replay_read
        m.d.comb += [
            bus.address.eq(Mux(replay, address, up.address)),
            bus.burstcount.eq(Mux(replay, count, up.burstcount)),
            bus.write.eq(Mux(replay, replay_write, up.write)),
            bus.read.eq(Mux(replay, replay_read, up.read)),
            bus.writedata.eq(Mux(replay, 0, up.writedata)),
            up.waitrequest.eq(bus.waitrequest | replay),
            up.readdata.eq(bus.readdata),
            up.readdatavalid.eq(bus.readdatavalid & (stale == 0)),
        ]
        with m.If(~replay & (beats_left == 0) & (up.read | up.write)):
            m.d.sync += [address.eq(up.address), count.eq(up.burstcount)]

        beat = bus.write & ~bus.waitrequest
        last_beat = beat & ((beats_left == 1) | ((beats_left == 0) & (bus.burstcount == 1)))
        with m.If(beat):
            m.d.sync += beats_left.eq(Mux(beats_left == 0, bus.burstcount - 1, beats_left - 1))
        asked = Mux(bus.read & ~bus.waitrequest, bus.burstcount, 0)
        m.d.sync += owed.eq(owed + asked - bus.readdatavalid)
        with m.If(bus.readdatavalid & (stale != 0)):
            m.d.sync += stale.eq(stale - 1)
        with m.If(replay_write & last_beat):
            m.d.sync += replay_write.eq(0)
        with m.If(replay_read & ~bus.waitrequest):
            m.d.sync += replay_read.eq(0)

        with m.If(self.reset & ~replay):
            # every read word due after this cycle is stale, and so are those of
            # a read held now; a write burst started or held and not ended now goes on
            held_read = up.read & bus.waitrequest
            m.d.sync += [stale.eq(owed + asked - bus.readdatavalid),
                         replay_read.eq(held_read),
                         replay_write.eq(((beats_left != 0) | up.write) & ~last_beat)]
        with m.If(replay_read & ~bus.waitrequest):
            m.d.sync += stale.eq(stale + count - (bus.readdatavalid & (stale != 0)))
        return m
