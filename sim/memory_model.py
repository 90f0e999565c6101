"""A simulation model of the external memory: an Avalon-MM slave with random timing.

Written in Amaranth, so that the same model (and the same seed) runs in every
simulator: Amaranth's, and the emitted Verilog under Icarus and Verilator.
Each cycle a 32-bit xorshift generator decides whether `waitrequest` is up
(chance wait/256) and how late a read burst accepted now may start answering
(latency + 0..spread cycles, in order behind earlier bursts); once answering,
a word may still be held back (chance gap/256). Writes are stored on every
beat taken. The model counts the master's breaches of the Avalon-MM rules in
`violations`: read and write together, a command or write beat changed while
held by waitrequest, address or burstcount changed within a write burst, a
burstcount outside 1..mem_burst, a misaligned address, a write into the
words of a read not yet answered.
"""

from dataclasses import dataclass

from amaranth.hdl import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, fifo, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from ..hdl.avalon import avalon_master_signature
from ..hdl.band_pooler import BandPooler

__all__ = ["MemoryTiming", "AvalonMemoryModel", "MemoryBench", "BandPoolerBench"]


@dataclass(frozen=True)
class MemoryTiming:
    wait: int = 0          # chance of waitrequest on a cycle, in 1/256
    latency: int = 4       # cycles from a read command to its first word, at least
    spread: int = 0        # extra random latency 0..spread (spread + 1 a power of two)
    gap: int = 0           # chance that an answering burst skips a cycle, in 1/256
    seed: int = 1

    def __post_init__(self):
        for name, lo, hi in (("wait", 0, 255), ("latency", 1, 1 << 12), ("gap", 0, 255)):
            if not lo <= getattr(self, name) <= hi:
                raise ValueError(f"{name} = {getattr(self, name)} is out of range: allowed {lo}..{hi}")
        if self.spread < 0 or (self.spread + 1) & self.spread:
            raise ValueError(f"spread = {self.spread} is out of range: allowed 2^n - 1")
        if not 1 <= self.seed < 1 << 32:
            raise ValueError(f"seed = {self.seed} is out of range: allowed 1..2^32-1")


def _command_layout(params):
    return data.StructLayout({"word": unsigned(32), "count": unsigned(params.burst_bits),
                              "due": unsigned(32)})


class AvalonMemoryModel(wiring.Component):
    """An Avalon-MM slave of `words` words (addresses wrap) with random timing.

    Members
    -------
    bus : In(avalon_master_signature(params))
    violations, reads, writes : Out(32)
        Rule breaches seen; read words answered; write beats taken.
    """

    def __init__(self, params, words, timing=MemoryTiming()):
        self.params, self.words, self.timing = params, words, timing
        super().__init__({
            "bus": In(avalon_master_signature(params)),
            "violations": Out(32), "reads": Out(32), "writes": Out(32),
        })

    def elaborate(self, platform):
        m = Module()
        p, t, bus = self.params, self.timing, self.bus
        m.submodules.store = store = Memory(shape=unsigned(p.mem_data_bits), depth=self.words,
                                            init=[])
        m.submodules.queue = queue = fifo.SyncFIFO(width=_command_layout(p).size,
                                                   depth=4 * p.mem_pending)
        shift = p.mem_word_bytes.bit_length() - 1
        word_bits = max(1, (self.words - 1).bit_length())

        rnd = Signal(32, init=t.seed)
        x1 = Signal(32)
        x2 = Signal(32)
        m.d.comb += [x1.eq(rnd ^ (rnd << 13)), x2.eq(x1 ^ (x1 >> 17))]
        m.d.sync += rnd.eq(x2 ^ (x2 << 5))
        now = Signal(32)
        m.d.sync += now.eq(now + 1)

        beats_left = Signal(p.burst_bits)
        burst_word = Signal(32)
        burst_count = Signal(p.burst_bits)
        busy = ~queue.w_rdy
        m.d.comb += bus.waitrequest.eq((rnd[0:8] < t.wait) | busy)
        take = ~bus.waitrequest
        word = bus.address >> shift

        wr = store.write_port()
        m.d.comb += [wr.data.eq(bus.writedata), wr.en.eq(bus.write & take)]
        with m.If(bus.write & take):
            m.d.sync += self.writes.eq(self.writes + 1)
            with m.If(beats_left == 0):
                m.d.comb += wr.addr.eq(word)
                m.d.sync += [burst_word.eq(word + 1), burst_count.eq(bus.burstcount),
                             beats_left.eq(bus.burstcount - 1)]
            with m.Else():
                m.d.comb += wr.addr.eq(burst_word)
                m.d.sync += [burst_word.eq(burst_word + 1), beats_left.eq(beats_left - 1)]

        command = data.View(_command_layout(p), queue.w_data)
        m.d.comb += [command.word.eq(word), command.count.eq(bus.burstcount),
                     command.due.eq(now + t.latency + (rnd[8:20] & t.spread)),
                     queue.w_en.eq(bus.read & take & (beats_left == 0))]
        self._answer(m, store, queue, rnd, now, word_bits)
        hazard = self._hazards(m, queue, word, beats_left, burst_word)
        self._police(m, beats_left, burst_count, shift, hazard)
        return m

    def _hazards(self, m, queue, word, beats_left, burst_word):
        """A write into the words of a read still to be answered: this model
        answers from the memory as it is then, a real one as it was at the
        read; the master must not rely on either (a conservative range check)."""
        bus = self.bus
        waiting = Signal(range(4 * self.params.mem_pending + 2))     # reads not yet answered
        lo, hi = Signal(32), Signal(32)
        accept = queue.w_en
        answered = queue.r_en
        m.d.sync += waiting.eq(waiting + accept - answered)
        end = word + bus.burstcount - 1
        with m.If(accept):
            with m.If((waiting == 0) | ((waiting == 1) & answered)):
                m.d.sync += [lo.eq(word), hi.eq(end)]
            with m.Else():
                m.d.sync += [lo.eq(Mux(word < lo, word, lo)), hi.eq(Mux(end > hi, end, hi))]
        target = Mux(beats_left == 0, word, burst_word)
        return bus.write & ~bus.waitrequest & (waiting != 0) & (target >= lo) & (target <= hi)

    def _answer(self, m, store, queue, rnd, now, word_bits):
        """Read bursts answered in order, no earlier than their due cycle."""
        p, t, bus = self.params, self.timing, self.bus
        head = data.View(_command_layout(p), queue.r_data)
        sent = Signal(p.burst_bits)
        rd = store.read_port()
        go = queue.r_rdy & ((now - head.due)[:32] < (1 << 31)) & ~(rnd[20:28] < t.gap)
        m.d.comb += [rd.addr.eq((head.word + sent)[:word_bits]), rd.en.eq(1)]
        m.d.sync += bus.readdatavalid.eq(go)
        m.d.comb += bus.readdata.eq(rd.data)
        m.d.comb += queue.r_en.eq(go & (sent == head.count - 1))
        with m.If(go):
            m.d.sync += self.reads.eq(self.reads + 1)
            with m.If(sent == head.count - 1):
                m.d.sync += sent.eq(0)
            with m.Else():
                m.d.sync += sent.eq(sent + 1)

    def _police(self, m, beats_left, burst_count, shift, hazard):
        p, bus = self.params, self.bus
        held = Signal()
        now = Cat(bus.read, bus.write, bus.address, bus.burstcount,
                  Mux(bus.write, bus.writedata, 0))
        before = Signal(len(now))
        m.d.sync += [held.eq((bus.read | bus.write) & bus.waitrequest), before.eq(now)]
        start = Signal(32)
        with m.If(bus.write & ~bus.waitrequest & (beats_left == 0)):
            m.d.sync += start.eq(bus.address)
        moved = bus.write & (beats_left != 0) & ((bus.address != start) |
                                                 (bus.burstcount != burst_count))
        bad = ((bus.read & bus.write) | (held & (now != before)) | moved | hazard |
               ((bus.read | bus.write) & (beats_left == 0) &
                ((bus.burstcount == 0) | (bus.burstcount > p.mem_burst) |
                 (bus.address[:shift] != 0 if shift else 0))) |
               (bus.read & (beats_left != 0)))
        with m.If(bad):
            m.d.sync += self.violations.eq(self.violations + 1)


class MemoryBench(wiring.Component):
    """A component with an Avalon-MM `mem` port, the memory model on it: every
    other member of the component's, and the model's counters."""

    def __init__(self, dut, params, *, timing=MemoryTiming()):
        self.dut, self.params, self.timing = dut, params, timing
        members = {name: member for name, member in dut.signature.members.items()
                   if name != "mem"}
        super().__init__(members | {"violations": Out(32), "reads": Out(32),
                                    "writes": Out(32)})

    def elaborate(self, platform):
        m = Module()
        m.submodules.dut = dut = self.dut
        m.submodules.memory = memory = AvalonMemoryModel(
            self.params, 2 * self.params.frame_words, self.timing)
        wiring.connect(m, dut.mem, memory.bus)
        for name, member in dut.signature.members.items():
            if name == "mem":
                continue
            ours, theirs = getattr(self, name), getattr(dut, name)
            if member.is_signature:
                wiring.connect(m, wiring.flipped(ours), theirs)
            elif member.flow == In:
                m.d.comb += theirs.eq(ours)
            else:
                m.d.comb += ours.eq(theirs)
        m.d.comb += [self.violations.eq(memory.violations), self.reads.eq(memory.reads),
                     self.writes.eq(memory.writes)]
        return m


def BandPoolerBench(params, *, tag=unsigned(0), timing=MemoryTiming()):
    """BandPooler with the memory model on its Avalon-MM port: streams only."""
    return MemoryBench(BandPooler(params, tag=tag), params, timing=timing)
