"""The whole core in a bench: its interfaces as streams for the cycle engine.

SystemBench wraps hdl.core.Core: the Avalon-ST Video sink is the stream
`video` (data, sop, eop); the Avalon-MM slave is driven by `csr` (one stream
of reads and writes, in order) and answers reads on `csr_data`; the external
memory is the model of sim.memory_model; the pixel domain runs on the core
clock (the crossing itself is tested in tests/test_video_input.py), or, with
video_clock="sync", the video input has no crossing at all.
system_case builds the stimulus of a full run and the golden model's answers.
"""

import numpy as np
from amaranth.hdl import ClockDomain, ClockSignal, Module, ResetSignal, unsigned
from amaranth.lib import data, fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from ..hdl.core import Core, core_request_layout, core_result_layout
from ..model.avalon_video import control_packet, video_packet
from ..registers import RegisterMap
from .engine import BenchConfig
from .memory_model import AvalonMemoryModel, MemoryTiming

__all__ = ["SystemBench", "system_case", "video_beats", "video_beat_layout", "csr_layout"]


def video_beat_layout(params):
    return data.StructLayout({"data": unsigned(params.pixel_bits), "sop": unsigned(1),
                              "eop": unsigned(1)})


def csr_layout(params):
    """A register access: a write of `data`, or a read (its word comes on csr_data)."""
    return data.StructLayout({"address": unsigned(RegisterMap(params).address_bits),
                              "data": unsigned(32), "write": unsigned(1)})


class SystemBench(wiring.Component):
    def __init__(self, params, *, timing=MemoryTiming(), **core_args):
        self.params, self.timing = params, timing
        self.core = Core(params, **core_args)
        super().__init__({
            "video": In(stream.Signature(video_beat_layout(params))),
            "csr": In(stream.Signature(csr_layout(params))),
            "csr_data": Out(stream.Signature(32)),
            "requests": In(stream.Signature(core_request_layout(params))),
            "results": Out(stream.Signature(core_result_layout(params))),
            "violations": Out(32),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        if self.core._video_clock == "pixel":
            m.domains.pixel = ClockDomain("pixel", local=True)
            m.d.comb += [ClockSignal("pixel").eq(ClockSignal()),
                         ResetSignal("pixel").eq(ResetSignal())]
        m.submodules.core = core = self.core
        m.submodules.memory = memory = AvalonMemoryModel(p, 2 * p.frame_words, self.timing)
        wiring.connect(m, core.mem, memory.bus)
        m.d.comb += self.violations.eq(memory.violations)
        wiring.connect(m, wiring.flipped(self.requests), core.requests)
        wiring.connect(m, core.results, wiring.flipped(self.results))

        beat, video = self.video.payload, core.video
        m.d.comb += [video.data.eq(beat.data), video.startofpacket.eq(beat.sop),
                     video.endofpacket.eq(beat.eop), video.valid.eq(self.video.valid),
                     self.video.ready.eq(video.ready)]

        # register accesses: reads answered a cycle later go through a FIFO that
        # always has room for them
        m.submodules.answers = answers = fifo.SyncFIFOBuffered(width=32, depth=8)
        access, bus = self.csr.payload, core.csr
        room = answers.level < 5
        m.d.comb += [bus.address.eq(access.address), bus.writedata.eq(access.data),
                     bus.write.eq(self.csr.valid & access.write),
                     bus.read.eq(self.csr.valid & ~access.write & room),
                     self.csr.ready.eq(~bus.waitrequest & (access.write | room)),
                     answers.w_data.eq(bus.readdata), answers.w_en.eq(bus.readdatavalid),
                     self.csr_data.payload.eq(answers.r_data),
                     self.csr_data.valid.eq(answers.r_rdy), answers.r_en.eq(self.csr_data.ready)]
        return m


def video_beats(params, frame, *, cut=None):
    """The Avalon-ST Video packets of a frame: control, then video (cut short
    after `cut` pixels: a malformed frame)."""
    beats = control_packet(frame.shape[1], frame.shape[0]) + video_packet(frame)
    if cut is not None:
        beats = beats[:len(beats) - frame.size + cut]
        beats[-1] = type(beats[-1])(beats[-1].data, beats[-1].sop, True)
    layout = video_beat_layout(params)
    return [layout.const({"data": b.data, "sop": int(b.sop), "eop": int(b.eop)})
            .as_value().value for b in beats]


def system_case(params, dictionary, model, frames, groups, *, reset_at=None, idle=0.0,
                backpressure=0.0, seed=0):
    """A full run: the dictionary and the class matrix loaded through the
    registers, CONTROL.ENABLE, the frames as Avalon-ST Video, one group of
    requests per well-formed frame through the request sink, and once every
    result has come the status read back (the last group should reach the
    frame's last row, so that its frame is counted by then).

    `reset_at`: COMMAND.SOFT_RESET on that cycle, in the middle of frames[0]
    (which then has no group and counts once as a NO_SOF error: its pixels
    after the reset); nothing is loaded again (the reset keeps the dictionary,
    the class matrix and the row count); the other frames and the requests
    come after that.

    `frames` = [frame or (frame, cut)]: a frame cut after `cut` pixels of its
    first row is malformed and stores no row (its group is all OUT_OF_FRAME:
    docs/spec.md section 10). Expected:
    extract_pfv -> model.store.group_results -> model.likelihoods / labels.
    """
    from ..model import extract_pfv
    from ..model.pool import fits_request_fields
    from ..model.store import group_results
    from ..programs import classifier_program, dictionary_program
    from .cases import Case
    rmap = RegisterMap(params)
    access = csr_layout(params)

    def write(address, word):
        return ("csr", access.const({"address": address // 4, "data": word, "write": 1})
                .as_value().value)

    def read(name, after=None):
        item = ("csr", access.const({"address": rmap.offset(name) // 4}).as_value().value)
        return item + ((f"after:{after}",) if after else ())

    setup = dictionary_program(params, dictionary) + classifier_program(params, model)
    setup += [(rmap.offset("CONTROL"), rmap.encode("CONTROL", ENABLE=1))]
    inputs = [write(a, w) for a, w in setup] + [read("ID_MAGIC")]
    start = 2 * len(setup) + 100                   # video and requests after the loads
    errors = 0
    if reset_at is not None:
        if reset_at < start + 50:
            raise ValueError(f"reset_at = {reset_at} is out of range: allowed from "
                             f"{start + 50} (after the loads and the frame's start)")
        inputs += [("video", w, start) for w in video_beats(params, frames[0])]
        inputs.append(write(rmap.offset("COMMAND"), rmap.encode("COMMAND", SOFT_RESET=1))
                      + (reset_at,))
        frames, start, errors = frames[1:], reset_at + 200, 1

    good = []
    for frame in frames:
        image, cut = frame if isinstance(frame, tuple) else (frame, None)
        inputs += [("video", w, start) for w in video_beats(params, image, cut=cut)]
        if cut is None:
            good.append(extract_pfv(image, dictionary, params))
        elif cut < image.shape[1]:
            good.append(np.zeros((0, image.shape[1], -(-params.num_fields // 8)), np.uint8))
            errors += 1
        else:
            raise ValueError(f"cut = {cut} is out of range: allowed 0..{image.shape[1] - 1} "
                             f"(within the first row)")
    if len(groups) != len(good):
        raise ValueError(f"{len(groups)} request groups for {len(good)} frames")

    req, res = core_request_layout(params), core_result_layout(params)
    for rects in groups:           # what the request fields cannot carry, the driver answers
        rects = np.asarray(rects, np.int64).reshape(-1, 4)
        for rect in rects[~fits_request_fields(rects, params)].tolist():
            raise ValueError(f"request {rect} is out of range: allowed rows "
                             f"0..{(1 << params.row_bits) - 1}, columns "
                             f"0..{(1 << params.col_bits) - 1} (the request fields)")
    expected, tag = [], 0
    rows = len(model.bias)
    for g, ((fvs, codes), rects) in enumerate(zip(group_results(good, groups, params), groups)):
        cl, labels = model.likelihoods(fvs), model.labels(fvs)
        for k, rect in enumerate(np.asarray(rects, np.int64).reshape(-1, 4).tolist()):
            last, want = int(k == len(rects) - 1), tag % 2
            inputs.append(("requests", req.const({
                "r0": rect[0], "c0": rect[1], "r1": rect[2], "c1": rect[3],
                "tag": {"tag": {"want_fv": want, "tag": tag}, "last": last}})
                .as_value().value, start))
            word = res.const({
                "likelihoods": [int(v) for v in cl[k]] + [0] * (params.num_classes - rows),
                "label": int(labels[k]), "fv": fvs[k].tolist(), "want_fv": want,
                "tag": {"error": int(codes[k]), "tag": tag, "last": last}}).as_value().value
            expected.append(word)
            tag += 1
    bad_requests = sum(int((c != 0).sum()) for _, c in group_results(good, groups, params))
    inputs += [read(name, "results") for name in
               ("FRAME_COUNT", "VIDEO_ERROR_COUNT", "REQUEST_ERROR_COUNT")]
    cut_frames = errors - (reset_at is not None)
    answers = [0x42524643, len(good) - cut_frames, errors, bad_requests]
    budget = len(inputs) * 4 + sum(len(g) for g in groups) * (
        params.num_classes * params.feature_len + 6000) + 20 * params.frame_words
    config = BenchConfig(inputs=inputs, outputs={"results": len(expected), "csr_data": 4},
                         idle=idle, backpressure=backpressure, seed=seed, lanes=True,
                         max_cycles=budget, drain_cycles=64, probes=["violations"])
    return Case(config, {"results": expected, "csr_data": answers},
                probes={"violations": 0})
