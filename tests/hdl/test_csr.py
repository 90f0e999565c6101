"""The Avalon-MM control/status slave in Amaranth's simulator: every value that
leaves it, bit for bit, against what was written; random idle cycles between
bus transactions and random backpressure on its streams."""

import random

import numpy as np
import pytest
from amaranth.hdl import Elaboratable, Module, Value
from amaranth.lib import data, wiring
from amaranth.sim import Simulator

from brfcore import CoreParams
from brfcore.hdl.csr import ControlStatus
from brfcore.hdl.extractor import FeatureExtractor
from brfcore.hdl.layouts import (ClassLoadKind, TAG, class_load_layout, field_load_layout, pack,
                                 region_request_layout, region_result_layout)
from brfcore.hdl.region_classifier import RegionClassifier
from brfcore.model import QuantizedClassifier
from brfcore.model.pool import check_requests, pool_features
from brfcore.registers import Access, RegisterMap
from brfcore.sim.cases import pfv_items
from brfcore.sim.memory_model import AvalonMemoryModel, MemoryTiming

# small and uneven: K = 6 leaves gaps in the power-of-two windows (G = 24 of 32)
SMALL = CoreParams(num_fields=6, num_classes=3, max_width=64, max_height=32,
                   max_quadrant=8, request_depth=16)
WIDE = SMALL.replace(patch_size=7, bias_bits=36)          # 49-bit fields, 36-bit biases
STREAMS = ("dictionary", "classes", "requests")


def _signed(value, bits):
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >> (bits - 1) else value


class Bench:
    """The slave with a bus master, a sink on each load stream (random ready,
    stream rules checked), a result source (random idle) and a read monitor."""

    def __init__(self, params, *, seed=0, idle=0.3, ready=0.6, results=(), result_idle=0.5,
                 top=None, sinks=STREAMS):
        self.params, self.top, self.sinks = params, top, sinks
        self.dut = ControlStatus(params) if top is None else top.csr
        self.map = self.dut.map
        self.rng = random.Random(seed)
        self.idle, self.result_idle = idle, result_idle
        self.ready = {name: ready for name in STREAMS}
        self.stalled = {name: 0 for name in STREAMS}
        self.got = {name: [] for name in STREAMS}
        self.results = list(results)
        self.violations, self.latencies = [], []
        self.reads = self.valid_cycles = 0
        self.reset_cycles, self.cycle = [], 0

    def stall(self, name, cycles):
        """Hold the stream's ready low for the next `cycles` cycles."""
        self.stalled[name] = cycles

    def run(self, scenario):
        sim = Simulator(self.dut if self.top is None else self.top)
        sim.add_clock(1e-8)
        for name in self.sinks:
            sim.add_testbench(self._sink(name), background=True)
        if self.results:
            sim.add_testbench(self._source, background=True)
        sim.add_testbench(self._monitor, background=True)

        async def main(ctx):
            self.ctx = ctx
            await scenario(self)
            await ctx.tick().repeat(30)           # let the streams drain
        sim.add_testbench(main)
        sim.run()
        assert self.violations == []
        assert self.valid_cycles == self.reads, "readdatavalid without a read, or missing"
        assert set(self.latencies) <= {self.dut.read_latency}
        return self

    # -- background testbenches ---------------------------------------------------------
    def _sink(self, name):
        s = getattr(self.dut, name)

        async def sink(ctx):
            offered = None
            while True:
                if self.stalled[name]:
                    self.stalled[name] -= 1
                    ready = False
                else:
                    ready = self.rng.random() < self.ready[name]
                ctx.set(s.ready, ready)
                _, _, valid, payload, soft_reset = await ctx.tick().sample(
                    s.valid, Value.cast(s.payload), self.dut.control.soft_reset)
                if offered is not None and (not valid or payload != offered):
                    self.violations.append(f"{name}: {offered:#x} withdrawn or changed")
                offered = None
                if valid and ready:
                    self.got[name].append(payload)
                elif valid and not soft_reset:          # the stream restarts with the core
                    offered = payload
        return sink

    async def _source(self, ctx):
        s = self.dut.results
        for value in self.results:
            while self.rng.random() < self.result_idle:
                await ctx.tick()
            ctx.set(s.valid, 1)
            ctx.set(Value.cast(s.payload), value)
            while not (await ctx.tick().sample(s.ready))[2]:
                pass
            ctx.set(s.valid, 0)

    async def _monitor(self, ctx):
        while True:
            _, _, rdv, soft_reset = await ctx.tick().sample(self.dut.bus.readdatavalid,
                                                            self.dut.control.soft_reset)
            self.valid_cycles += rdv
            if soft_reset:
                self.reset_cycles.append(self.cycle)
            self.cycle += 1

    # -- the bus master -------------------------------------------------------------------
    def _address(self, where):
        return self.map.offset(where) if isinstance(where, str) else where

    async def gap(self):
        while self.rng.random() < self.idle:
            await self.ctx.tick()

    async def write(self, where, value, byteenable=0b1111):
        """Write a register (by name) or a byte address; returns the cycles it waited."""
        await self.gap()
        ctx, bus = self.ctx, self.dut.bus
        ctx.set(bus.address, self._address(where) // 4)
        ctx.set(bus.writedata, value)
        ctx.set(bus.byteenable, byteenable)
        ctx.set(bus.write, 1)
        waited = 0
        while (await ctx.tick().sample(bus.waitrequest))[2]:
            waited += 1
            assert waited < 1000, "waitrequest never drops"
        ctx.set(bus.write, 0)
        return waited

    async def read(self, where):
        await self.gap()
        ctx, bus = self.ctx, self.dut.bus
        ctx.set(bus.address, self._address(where) // 4)
        ctx.set(bus.read, 1)
        assert not (await ctx.tick().sample(bus.waitrequest))[2], "a read waited"
        ctx.set(bus.read, 0)
        self.reads += 1
        latency = 1
        while not ctx.get(bus.readdatavalid):
            await ctx.tick()
            latency += 1
            assert latency < 100, "no readdatavalid"
        self.latencies.append(latency)
        return ctx.get(bus.readdata)

    async def read_field(self, register, field):
        return self.map.decode(register, await self.read(register))[field]


def _load(layout, **fields):
    return pack(layout, fields)


# -- reset values, the ID block, RW read-back ----------------------------------------------

@pytest.mark.parametrize("params", [SMALL, CoreParams()])
def test_reset_values_and_id_block(params):
    async def scenario(b):
        for reg in b.map.registers:
            assert await b.read(reg.name) == reg.reset, reg.name
        assert await b.read("ID_MAGIC") == 0x42524643
        assert await b.read("ID_NUM_FIELDS") == params.num_fields
        assert await b.read("ID_FV_BITS") == params.fv_bits
        assert await b.read("ID_LIKELIHOOD_BITS") == params.likelihood_bits
        assert b.ctx.get(b.dut.frame.width) == params.max_width
        assert await b.read(0x0FC) == 0                     # an unused address
    Bench(params, seed=1).run(scenario)


def test_rw_read_back_with_byteenable():
    rw = [r for r in RegisterMap(SMALL).registers if r.access == Access.RW]

    async def scenario(b):
        model = {r.name: r.reset for r in rw}
        for _ in range(60):
            reg = b.rng.choice(rw)
            value, be = b.rng.getrandbits(32), b.rng.choice([0b1111, b.rng.getrandbits(4)])
            await b.write(reg.name, value, be)
            mask = sum(0xFF << 8 * i for i in range(4) if be >> i & 1)
            model[reg.name] = ((model[reg.name] & ~mask) | (value & mask)) & reg.mask
            check = b.rng.choice(rw)
            assert await b.read(check.name) == model[check.name], check.name
        ctl, size = b.map.decode("CONTROL", model["CONTROL"]), b.map.decode(
            "FRAME_SIZE", model["FRAME_SIZE"])
        control = b.dut.control
        frame = b.dut.frame
        assert b.ctx.get(control.enable) == ctl["ENABLE"]
        assert b.ctx.get(frame.force) == ctl["FRAME_SIZE_FIXED"]
        assert (b.ctx.get(frame.width), b.ctx.get(frame.height)) == \
            (size["WIDTH"], size["HEIGHT"])
        for reg in b.map.registers:
            if reg.access in (Access.WO, Access.PULSE):
                assert await b.read(reg.name) == 0, reg.name
    Bench(SMALL, seed=2).run(scenario)


def test_read_latency_and_pipelined_reads():
    names = ["ID_MAGIC", "ID_NUM_FIELDS", "SCRATCH", "FRAME_SIZE", "ID_VERSION", "STATUS"]

    latency = ControlStatus.read_latency

    async def scenario(b):
        await b.write("SCRATCH", 0x12345678)
        assert await b.read("SCRATCH") == 0x12345678
        ctx, bus = b.ctx, b.dut.bus
        await ctx.tick().repeat(latency)
        out = []
        for i in range(len(names) + latency):       # read i on cycle i, one per cycle
            ctx.set(bus.read, i < len(names))
            if i < len(names):
                ctx.set(bus.address, b.map.offset(names[i]) // 4)
            _, _, wait, rdv, rd = await ctx.tick().sample(bus.waitrequest, bus.readdatavalid,
                                                          bus.readdata)
            assert not wait
            assert rdv == (i >= latency), \
                f"cycle {i}: readdatavalid is not {latency} cycles after read"
            if rdv:
                out.append(rd)
        ctx.set(bus.read, 0)
        b.reads += len(names)
        expected = [b.map.register(n).reset for n in names]
        expected[2] = 0x12345678
        assert out == expected
    assert latency == 3
    bench = Bench(SMALL, seed=3).run(scenario)
    assert bench.latencies and set(bench.latencies) == {latency}


# -- status, counters, W1C flags, soft reset -------------------------------------------------

def test_counters_and_w1c_flags():
    async def scenario(b):
        ctx, status, video = b.ctx, b.dut.status, b.dut.video
        ctx.set(status.request_error, 1)
        await ctx.tick().repeat(5)
        ctx.set(status.request_error, 0)
        ctx.set(status.overflow, 1)
        await ctx.tick().repeat(3)
        ctx.set(status.overflow, 0)
        assert await b.read("REQUEST_ERROR_COUNT") == 5
        assert await b.read("OVERFLOW_COUNT") == 3
        assert await b.read("ERROR_FLAGS") == 0b110
        await b.write("ERROR_FLAGS", 0b1001)                # 0 bits leave; VIDEO, MISMATCH 0
        assert await b.read("ERROR_FLAGS") == 0b110
        await b.write("ERROR_FLAGS", 0b010)
        assert await b.read("ERROR_FLAGS") == 0b100
        await b.write("ERROR_FLAGS", 0b100, byteenable=0b1110)   # masked: no clear
        assert await b.read("ERROR_FLAGS") == 0b100
        await b.write("ERROR_FLAGS", 0b100)
        assert await b.read("ERROR_FLAGS") == 0
        ctx.set(status.request_error, 1)                    # a strobe wins over a clear
        await b.write("ERROR_FLAGS", 0b111)
        ctx.set(status.request_error, 0)
        assert await b.read("ERROR_FLAGS") == 0b010
        ctx.set(video.errors, 1)
        ctx.set(video.last_error, 5)
        ctx.set(video.frames, 0xBEEF)
        ctx.set(video.in_frame, 1)
        ctx.set(status.busy, 1)
        ctx.set(status.request_level, 13)
        await ctx.tick()                                # a flag follows a cycle later
        assert await b.read_field("ERROR_FLAGS", "VIDEO") == 1
        assert await b.read("VIDEO_ERROR_COUNT") == 1
        assert await b.read("LAST_VIDEO_ERROR") == 5
        assert await b.read("FRAME_COUNT") == 0xBEEF
        assert await b.read("REQUEST_LEVEL") == 13
        st = b.map.decode("STATUS", await b.read("STATUS"))
        assert st["BUSY"] == st["IN_FRAME"] == 1
        await b.write("ERROR_FLAGS", 0b1111)
        vi = b.dut.video_input
        for signal, value in [(vi.width, 1920), (vi.height, 1080), (vi.control, 1),
                              (vi.interlace, 0xA), (vi.skipped, 3)]:
            ctx.set(signal, value)
        await ctx.tick()
        assert await b.read("VIDEO_INPUT_SIZE") == 1080 << 16 | 1920
        assert await b.read("VIDEO_INPUT_STATUS") == 0xA1
        assert await b.read("VIDEO_SKIPPED_COUNT") == 3
        assert await b.read("ERROR_FLAGS") == 0             # skipped packets are no error
        ctx.set(vi.overflow, 9)
        await ctx.tick()                                # a flag follows a cycle later
        assert await b.read("ERROR_FLAGS") == 0b0100
        ctx.set(vi.mismatches, 2)
        await ctx.tick()                                # a flag follows a cycle later
        assert await b.read("ERROR_FLAGS") == 0b1100
        assert await b.read("VIDEO_OVERFLOW_COUNT") == 9
        assert await b.read("VIDEO_MISMATCH_COUNT") == 2
        assert await b.read("OVERFLOW_COUNT") == 3          # the core's own, unchanged
    Bench(SMALL, seed=4).run(scenario)


@pytest.mark.parametrize("core_counters_restart", [False, True])
def test_soft_reset_pulse(core_counters_restart):
    async def scenario(b):
        ctx = b.ctx
        await b.write("SCRATCH", 0xA5A5A5A5)
        await b.write("CONTROL", 1)
        ctx.set(b.dut.status.overflow, 1)
        ctx.set(b.dut.video.errors, 7)
        await ctx.tick().repeat(2)
        ctx.set(b.dut.status.overflow, 0)
        assert await b.read("OVERFLOW_COUNT") == 2
        assert await b.read("ERROR_FLAGS") == 0b101
        await b.write("COMMAND", 0)                         # no pulse for a 0
        assert b.reset_cycles == []
        await b.gap()
        ctx.set(b.dut.bus.address, b.map.offset("COMMAND") // 4)
        ctx.set(b.dut.bus.writedata, 1)
        ctx.set(b.dut.bus.write, 1)
        await ctx.tick()
        accepted = b.cycle - 1                          # the monitor counted that edge
        ctx.set(b.dut.bus.write, 0)
        assert ctx.get(b.dut.control.soft_reset) == 1
        await ctx.tick()
        if core_counters_restart:                       # the core was reset with it
            ctx.set(b.dut.video.errors, 0)
        await ctx.tick().repeat(3)
        assert b.reset_cycles == [accepted + 1], "one cycle, the cycle after the write"
        assert await b.read("COMMAND") == 0
        assert await b.read("OVERFLOW_COUNT") == 0
        assert await b.read("ERROR_FLAGS") == 0         # and no VIDEO flag from a restart
        assert await b.read("SCRATCH") == 0xA5A5A5A5    # registers stay
        assert await b.read("CONTROL") == 1
    Bench(SMALL, seed=5).run(scenario)


def test_reads_between_writes():
    """A read returns the words of the cycle after it: a write in the cycle
    after a read is not seen by it, a write in the cycle before is; reads and
    writes one per cycle."""
    async def scenario(b):
        ctx, bus = b.ctx, b.dut.bus
        scratch = b.map.offset("SCRATCH") // 4
        await b.write("SCRATCH", 1)
        out = []
        # cycle 0: read, 1: write 2, 2: read, 3: write 3, 4: read, 5: write 4, then idle
        for i in range(6 + ControlStatus.read_latency):
            ctx.set(bus.address, scratch)
            ctx.set(bus.read, i in (0, 2, 4))
            ctx.set(bus.write, i in (1, 3, 5))
            ctx.set(bus.writedata, 2 + i // 2)
            _, _, wait, rdv, rd = await ctx.tick().sample(bus.waitrequest, bus.readdatavalid,
                                                          bus.readdata)
            assert not wait
            if rdv:
                out.append(rd)
            ctx.set(bus.read, 0)
            ctx.set(bus.write, 0)
        b.reads += 3
        assert out == [1, 2, 3]
        assert await b.read("SCRATCH") == 4
    Bench(SMALL, seed=16).run(scenario)


# -- the load streams ------------------------------------------------------------------------

@pytest.mark.parametrize("params", [SMALL, WIDE], ids=["16-bit fields", "49-bit fields"])
def test_dictionary_window_and_commit(params):
    window = RegisterMap(params).window("DICT")
    field_dim = window.dims[0]
    layout, t = field_load_layout(params), params.patch_bits
    expected = []

    async def scenario(b):
        last, dirty = None, False
        await b.write("DICT_COMMIT", 1)                 # nothing written: no load
        for _ in range(40):
            if b.rng.random() < 0.2:
                word = b.rng.getrandbits(32)            # COMMIT is bit 0, the rest ignored
                await b.write("DICT_COMMIT", word)
                if word & 1 and dirty:
                    expected.append(_load(layout, index=last[0], field=last[1], commit=1))
                    dirty = False
                continue
            k = b.rng.randrange(1 << field_dim.bits)    # past K too: passed on, ignored there
            value = b.rng.getrandbits(32 * window.words)   # bits past T are ignored
            for n in range(window.words):
                await b.write(window.offset + 4 * (k * field_dim.stride + n),
                              value >> 32 * n & 0xFFFFFFFF)
            last, dirty = (k, value & ((1 << t) - 1)), True
            expected.append(_load(layout, index=k, field=last[1], commit=0))
    bench = Bench(params, seed=6).run(scenario)
    assert bench.got["dictionary"] == expected
    assert bench.got["classes"] == bench.got["requests"] == []


@pytest.mark.parametrize("params", [SMALL, WIDE], ids=["24-bit bias", "36-bit bias"])
def test_class_windows(params):
    rmap = RegisterMap(params)
    coef, bias = rmap.window("CLASS_COEF"), rmap.window("CLASS_BIAS")
    layout, expected = class_load_layout(params), []

    async def scenario(b):
        for _ in range(40):
            kind = b.rng.choice(["coef", "coef", "bias", "rows"])
            if kind == "coef":
                row = b.rng.randrange(1 << coef.dims[0].bits)      # past J too: passed on
                index = b.rng.randrange(1 << coef.dims[1].bits)    # past G too
                word = b.rng.getrandbits(32)
                await b.write(coef.offset + 4 * (row * coef.dims[0].stride + index), word)
                expected.append(_load(layout, kind=ClassLoadKind.COEF, row=row, index=index,
                                      value=_signed(word, params.coef_bits)))
            elif kind == "bias":
                row = b.rng.randrange(params.num_classes)
                value = b.rng.getrandbits(32 * bias.words)
                for n in range(bias.words):
                    await b.write(bias.address(row, word=n), value >> 32 * n & 0xFFFFFFFF)
                expected.append(_load(layout, kind=ClassLoadKind.BIAS, row=row, index=0,
                                      value=_signed(value, params.bias_bits)))
            else:
                word = b.rng.getrandbits(32)
                await b.write("CLASS_ROWS", word)
                rows = rmap.decode("CLASS_ROWS", word)["ROWS"]
                expected.append(_load(layout, kind=ClassLoadKind.ROWS, row=0, index=0,
                                      value=rows))
    bench = Bench(params, seed=7).run(scenario)
    assert bench.got["classes"] == expected
    assert bench.got["dictionary"] == []


def test_request_push():
    layout, expected = region_request_layout(SMALL, TAG, "band"), []

    async def scenario(b):
        for _ in range(30):
            start, end, tag = (b.rng.getrandbits(32) for _ in range(3))
            await b.write("REQUEST_START", start)
            await b.write("REQUEST_END", end)
            await b.write("REQUEST_TAG", tag)
            assert await b.read("REQUEST_TAG") == tag & b.map.register("REQUEST_TAG").mask
            s, e = b.map.decode("REQUEST_START", start), b.map.decode("REQUEST_END", end)
            t = b.map.decode("REQUEST_TAG", tag)
            await b.write("REQUEST_PUSH", 1)
            expected.append(_load(layout, r0=s["ROW"], c0=s["COL"], r1=e["ROW"], c1=e["COL"],
                                  tag={"tag": {"want_fv": t["WANT_FV"], "tag": t["TAG"]},
                                       "last": t["LAST"]}))
            if b.rng.random() < 0.3:
                await b.write("REQUEST_PUSH", 0)        # no push for a 0
    bench = Bench(SMALL, seed=8).run(scenario)
    assert bench.got["requests"] == expected


@pytest.mark.parametrize("name", STREAMS)
def test_waitrequest_while_a_stream_is_full(name):
    write = {"dictionary": ("DICT", "DICT_READY"), "classes": ("CLASS_COEF", "CLASS_READY"),
             "requests": ("REQUEST_PUSH", "REQUEST_READY")}[name]

    async def scenario(b):
        b.ready[name] = 1.0
        b.stall(name, 10_000)
        assert await b.write(write[0], 1) == 0          # fills the output register
        await b.ctx.tick().repeat(3)
        assert await b.read_field("STATUS", write[1]) == 0
        assert await b.write("SCRATCH", 5) == 0         # registers never wait
        b.stall(name, 40)
        waited = await b.write(write[0], 1)             # waits until ready comes back
        assert 30 <= waited <= 45
        await b.ctx.tick().repeat(3)
        assert await b.read_field("STATUS", write[1]) == 1
    bench = Bench(SMALL, seed=9, idle=0.0).run(scenario)
    assert len(bench.got[name]) == 2


# -- the result window -------------------------------------------------------------------------

@pytest.mark.parametrize("params", [SMALL, SMALL.replace(coef_bits=18, bias_bits=40)],
                         ids=["1-word likelihoods", "2-word likelihoods"])
def test_result_window(params):
    layout = region_result_layout(params, TAG, "band")
    rng = random.Random(10)
    results = [rng.getrandbits(layout.size) for _ in range(6)]
    rmap = RegisterMap(params)
    fv_window, lk_window = rmap.window("RESULT_FV"), rmap.window("RESULT_LIKELIHOOD")
    lk_words = lk_window.words

    async def scenario(b):
        for value in results:
            for _ in range(200):
                if await b.read_field("RESULT_META", "VALID"):
                    break
            else:
                raise AssertionError("no result held")
            assert await b.read_field("STATUS", "RESULT_VALID") == 1
            r = data.Const(layout, value)
            meta = b.map.decode("RESULT_META", await b.read("RESULT_META"))
            assert meta == {"VALID": 1, "WANT_FV": r.want_fv, "ERROR": r.tag.error,
                            "LAST": r.tag.last, "LABEL": r.label, "TAG": r.tag.tag}
            for g in range(1 << fv_window.dims[0].bits):
                want = r.fv[g] if g < params.feature_len else 0
                assert await b.read(fv_window.offset + 4 * g) == want, f"FV[{g}]"
            for j in range(1 << lk_window.dims[0].bits):
                cl = r.likelihoods[j] if j < params.num_classes else 0
                for n in range(lk_words):
                    got = await b.read(lk_window.offset + 4 * (j * lk_words + n))
                    assert got == (cl >> 32 * n) & 0xFFFFFFFF, f"CL[{j}] word {n}"
            await b.write("RESULT_POP", 1)
        await b.ctx.tick().repeat(3)
        assert await b.read_field("RESULT_META", "VALID") == 0
    assert lk_words == (2 if params.likelihood_bits > 32 else 1)
    Bench(params, seed=11, results=results).run(scenario)


def test_soft_reset_drops_a_pending_request():
    async def scenario(b):
        b.stall("requests", 10_000)
        await b.write("REQUEST_PUSH", 1)
        await b.write("COMMAND", 1)
        await b.ctx.tick().repeat(2)
        assert b.ctx.get(b.dut.requests.valid) == 0
        assert await b.read_field("STATUS", "REQUEST_READY") == 1
        b.stall("requests", 0)
    bench = Bench(SMALL, seed=13).run(scenario)
    assert bench.got["requests"] == []


# -- wired to the real blocks: a CPU without DMA, against the golden model -----------------------

class _CoreSlice(Elaboratable):
    """The slave connected as the core top level connects it; the frame's PFVs
    come from the test into the band store, on the external-memory model."""

    def __init__(self, params):
        self.csr = ControlStatus(params)
        self.extract = FeatureExtractor(params)
        self.regions = RegionClassifier(params, tag=TAG, store="band")
        self.memory = AvalonMemoryModel(params, 2 * params.frame_words,
                                        MemoryTiming(wait=40, latency=6, spread=3))

    def elaborate(self, platform):
        m = Module()
        m.submodules.csr, m.submodules.extract = self.csr, self.extract
        m.submodules.regions, m.submodules.memory = self.regions, self.memory
        wiring.connect(m, self.csr.dictionary, self.extract.load)
        wiring.connect(m, self.extract.status, self.csr.video)
        wiring.connect(m, self.regions.mem, self.memory.bus)
        wiring.connect(m, self.csr.classes, self.regions.load)
        wiring.connect(m, self.csr.requests, self.regions.i)
        wiring.connect(m, self.regions.o, self.csr.results)
        return m


def test_classify_requests_through_the_registers():
    p, (h, w) = SMALL.replace(macs=8), (12, 20)       # 8 MACs: G = 24 in 3 groups
    rng = np.random.default_rng(14)
    volume = (rng.integers(0, 1 << p.num_fields, (h, w, 1)) & 0xFF).astype(np.uint8)
    items = pfv_items(p, volume)
    coefs = rng.integers(*p.coef_range, (p.num_classes, p.feature_len), endpoint=True)
    bias = rng.integers(*p.bias_range, p.num_classes, endpoint=True)
    rows = 2                                                # R < J: row 2 reads 0
    rects = [[0, 0, 11, 15], [3, 4, 9, 15], [5, 5, 5, 5], [2, 7, 11, 8],
                      [0, 0, 0, 0], [1, 1, h, 3], [6, 6, 2, 9], [0, 4, 11, 19], [4, 2, 7, 19]]
    codes = check_requests(rects, (h, w), p)
    fvs = np.zeros((len(rects), p.feature_len), np.int64)
    fvs[codes == 0] = pool_features(volume, [r for r, e in zip(rects, codes) if e == 0], p)
    golden = QuantizedClassifier(coefs[:rows], bias[:rows], np.arange(rows))
    likelihoods, labels = golden.likelihoods(fvs), golden.labels(fvs)
    codes = codes.tolist()
    assert codes == [0, 0, 0, 0, 0, 1, 2, 0, 3]                 # one of each error

    async def scenario(b):
        rmap = b.map
        pfv = b.top.regions.pfv
        for word in items:                                  # the frame into external memory
            b.ctx.set(pfv.valid, 1)
            b.ctx.set(pfv.payload.as_value(), word)
            await b.ctx.tick().until(pfv.ready)
        b.ctx.set(pfv.valid, 0)
        coef_w, bias_w = rmap.window("CLASS_COEF"), rmap.window("CLASS_BIAS")
        for j in range(p.num_classes):
            for g in range(p.feature_len):
                await b.write(coef_w.address(j, g), int(coefs[j, g]) & 0xFFFFFFFF)
            await b.write(bias_w.address(j), int(bias[j]) & 0xFFFFFFFF)
        await b.write("CLASS_ROWS", rows)
        for n, (r0, c0, r1, c1) in enumerate(rects):
            await b.write("REQUEST_START", rmap.encode("REQUEST_START", ROW=r0, COL=c0))
            await b.write("REQUEST_END", rmap.encode("REQUEST_END", ROW=r1, COL=c1))
            await b.write("REQUEST_TAG", rmap.encode("REQUEST_TAG", TAG=100 + n, WANT_FV=n % 2,
                                                     LAST=int(n == len(rects) - 1)))
            await b.write("REQUEST_PUSH", 1)
        for n in range(len(rects)):
            for _ in range(500):
                meta = rmap.decode("RESULT_META", await b.read("RESULT_META"))
                if meta["VALID"]:
                    break
            else:
                raise AssertionError(f"no result for request {n}")
            assert meta == {"VALID": 1, "WANT_FV": n % 2, "ERROR": codes[n],
                            "LAST": int(n == len(rects) - 1), "LABEL": int(labels[n]),
                            "TAG": 100 + n}, f"request {n}"
            fv = [await b.read(rmap.window("RESULT_FV").address(g))
                  for g in range(p.feature_len)]
            assert fv == fvs[n].tolist(), f"FV of request {n}"
            cl = [_signed(await b.read(rmap.window("RESULT_LIKELIHOOD").address(j)), 32)
                  for j in range(p.num_classes)]
            assert cl == likelihoods[n].tolist() + [0] * (p.num_classes - rows), f"CL {n}"
            await b.write("RESULT_POP", 1)
        assert await b.read("FRAME_COUNT") == 0 and await b.read("ERROR_FLAGS") == 0
    Bench(p, seed=15, top=_CoreSlice(p), sinks=()).run(scenario)
