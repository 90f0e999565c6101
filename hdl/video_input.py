"""Video input: an Avalon-ST Video sink in the pixel clock domain, crossing
into the core's `sync` domain as brfcore's framed pixel stream.

Function (bit-exact model: model.avalon_video.sink_events). Packets follow
Intel's Avalon-ST Video protocol ("Video and Image Processing Suite User
Guide", UG 683416, 2.2 and 2.2.1): the first beat of a packet holds its type in
the low nibble, 0 = video, 15 = control (then nine nibbles: width[15:0],
height[15:0], interlacing[3:0], most significant first, one per beat in the
low 4 bits), anything else is skipped and counted. One colour plane of
`pixel_bits` per beat, readyLatency 0 (a VIP source with readyLatency 1 is
connected through the timing adapter Platform Designer inserts, Platform
Designer user guide UG 683364, 3.2.1 "Avalon-ST Adapters").

A video packet becomes (pixel, sof, eol, eof), docs/spec.md section 8: sof on
its first pixel, eol every X pixels, eof on endofpacket. X (and H) come from
the last complete control packet, or from the `frame` register when none came
since reset or when `frame.force` is set; they are taken at the packet's type
beat. The markers are generated so that TakePatch checks the length: a packet
that ends inside a line ends in a SHORT_LINE, a packet cut by a new
startofpacket has no eof (EARLY_SOF at the next frame), an X beyond max_width
is TOO_LARGE. A packet ending at a line boundary is a frame of the rows it has
(the height is the stream's); every video packet whose length is not X x H is
counted in `status.mismatches`.

Flow control. `i.ready` is low only inside a video packet while the FIFO is
full: backpressure to the source. Control and skipped beats are always taken.
Each cycle with `i.valid` and not `i.ready` is counted in `status.overflow`:
stall cycles for a source that honours ready, lost pixels for one that does
not (a Clocked Video Input without its own FIFO); the lost pixels then show
as a SHORT_LINE or a mismatch.

Crossing: the stream through `AsyncFIFOBuffered` (`fifo_depth` words, rounded
up to 2^n + 1), the `frame` register into the pixel domain and the pixel-side
counters into `sync` by a toggle handshake (each value arrives whole, a few
cycles late). Latency: the beat's pixel clock edge, then about 4 `sync` cycles
through the FIFO (tests/test_video_input.py measures it). Legal: pixel_bits >= 4
(the type nibble), fifo_depth >= 2; everything else CoreParams allows.
"""

import enum

from amaranth.hdl import Cat, Elaboratable, Module, Mux, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.fifo import AsyncFIFOBuffered, SyncFIFOBuffered
from amaranth.lib.wiring import In, Out

from ..spec import CONTROL, VIDEO
from .layouts import video_layout

__all__ = ["VideoInput", "avalon_st_video_signature", "frame_size_signature",
           "video_input_status_signature"]


def avalon_st_video_signature(params):
    """Avalon-ST Video, one symbol of pixel_bits a beat, as seen by the source."""
    return wiring.Signature({
        "data": Out(params.pixel_bits),
        "startofpacket": Out(1),
        "endofpacket": Out(1),
        "valid": Out(1),
        "ready": In(1),
    })


def frame_size_signature():
    """The frame-size register, driven by the register map (sync domain)."""
    return wiring.Signature({
        "width": Out(16),              # X when no control packet came (or force)
        "height": Out(16),             # H, for the mismatch count only
        "force": Out(1),               # use the register even after a control packet
    })


def video_input_status_signature():
    """What the video input saw, in the sync domain (16-bit counters wrap)."""
    return wiring.Signature({
        "width": Out(16),              # of the last complete control packet
        "height": Out(16),
        "interlace": Out(4),
        "control": Out(1),             # a complete control packet came since reset
        "overflow": Out(16),           # pixel cycles with valid and not ready
        "mismatches": Out(16),         # video packets whose length is not X x H
        "skipped": Out(16),            # packets of other types
    })


class _State(enum.Enum):
    IDLE = 0        # between packets
    CONTROL = 1
    VIDEO = 2
    SKIP = 3


class _Mirror(Elaboratable):
    """`o` (o_domain) follows `i` (i_domain) through a req/ack toggle handshake:
    a copy is taken while the previous one is acknowledged, so `o` only ever
    holds whole values that `i` had."""

    def __init__(self, width, *, i_domain, o_domain):
        self.i, self.o = Signal(width), Signal(width)
        self._i_domain, self._o_domain = i_domain, o_domain

    def elaborate(self, platform):
        m = Module()
        held = Signal.like(self.i)
        req, ack, req_seen, ack_seen = Signal(), Signal(), Signal(), Signal()
        m.submodules.req = FFSynchronizer(req, req_seen, o_domain=self._o_domain)
        m.submodules.ack = FFSynchronizer(ack, ack_seen, o_domain=self._i_domain)
        with m.If(ack_seen == req):
            m.d[self._i_domain] += [held.eq(self.i), req.eq(~req)]
        with m.If(req_seen != ack):
            m.d[self._o_domain] += [self.o.eq(held), ack.eq(~ack)]
        return m


class VideoInput(wiring.Component):
    """Avalon-ST Video sink (pixel domain) to the framed pixel stream (sync).

    Members
    -------
    i : In(avalon_st_video_signature(params)), pixel domain
        Video, control and other packets.
    o : Out(stream.Signature(video_layout(params))), sync domain
        Pixels with sof / eol / eof, for TakePatch.
    frame : In(frame_size_signature()), sync domain
        Frame size used until a control packet comes, or always with `force`.
    status : Out(video_input_status_signature()), sync domain
        The last control packet's frame size, and the counters.
    """

    def __init__(self, params, *, fifo_depth=17, pixel_domain="pixel"):
        self._check(params, fifo_depth)
        self.params = params
        self.fifo_depth = fifo_depth
        self.pixel_domain = pixel_domain
        super().__init__({
            "i": In(avalon_st_video_signature(params)),
            "o": Out(stream.Signature(video_layout(params))),
            "frame": In(frame_size_signature()),
            "status": Out(video_input_status_signature()),
        })

    @staticmethod
    def _check(params, fifo_depth):
        if params.pixel_bits < 4:
            raise ValueError(f"pixel_bits = {params.pixel_bits} is out of range for an "
                             f"Avalon-ST Video sink: allowed 4..16 (the type nibble)")
        if isinstance(fifo_depth, bool) or not isinstance(fifo_depth, int):
            raise TypeError(f"fifo_depth must be an integer, not {fifo_depth!r}")
        if fifo_depth < 2:
            raise ValueError(f"fifo_depth = {fifo_depth} is out of range: allowed 2 or more")

    def elaborate(self, platform):
        m = Module()
        p, px = self.params, self.pixel_domain
        i, o, status = self.i, self.o, self.status

        if px == "sync":             # a source on the core clock: no crossing
            fifo = SyncFIFOBuffered(width=video_layout(p).size, depth=self.fifo_depth)
        else:
            fifo = AsyncFIFOBuffered(width=video_layout(p).size, depth=self.fifo_depth,
                                     r_domain="sync", w_domain=px)
        m.submodules.fifo = fifo
        m.d.comb += [o.valid.eq(fifo.r_rdy), o.payload.eq(fifo.r_data), fifo.r_en.eq(o.ready)]

        # -- the frame register into the pixel domain ----------------------------
        frame = Cat(self.frame.width, self.frame.height, self.frame.force)
        m.submodules.frame_cdc = frame_cdc = _Mirror(len(frame), i_domain="sync", o_domain=px)
        m.d.comb += frame_cdc.i.eq(frame)
        r_width, r_height, r_force = frame_cdc.o[:16], frame_cdc.o[16:32], frame_cdc.o[32]

        # -- pixel domain: parse packets, mark the pixels ------------------------
        state = Signal(_State)
        nibbles = Signal(range(10))                 # control nibbles taken
        shift = Signal(36)                          # D0 .. D8, D8 in the low nibble
        x, y, width, height = Signal(16), Signal(16), Signal(16), Signal(16)
        first = Signal()
        c_width, c_height, c_interlace, c_seen = Signal(16), Signal(16), Signal(4), Signal()
        overflow, mismatches, skipped = Signal(16), Signal(16), Signal(16)

        in_video = state == _State.VIDEO
        m.d.comb += i.ready.eq(~in_video | fifo.w_rdy)
        beat = i.valid & i.ready
        kind = i.data[:4]
        line_end = x == width - 1
        frame_end = line_end & (y == height - 1)

        with m.If(i.valid & ~i.ready):
            m.d[px] += overflow.eq(overflow + 1)

        with m.If(beat & i.startofpacket):
            cut = in_video
            empty_video = (kind == VIDEO) & i.endofpacket
            m.d[px] += mismatches.eq(mismatches + cut + empty_video)
            with m.If(kind == VIDEO):
                use_control = c_seen & ~r_force
                m.d[px] += [state.eq(_State.VIDEO), x.eq(0), y.eq(0), first.eq(1),
                            width.eq(Mux(use_control, c_width, r_width)),
                            height.eq(Mux(use_control, c_height, r_height))]
            with m.Elif(kind == CONTROL):
                m.d[px] += [state.eq(_State.CONTROL), nibbles.eq(0)]
            with m.Else():
                m.d[px] += [state.eq(_State.SKIP), skipped.eq(skipped + 1)]
            with m.If(i.endofpacket):
                m.d[px] += state.eq(_State.IDLE)

        with m.Elif(beat):
            with m.If(i.endofpacket):
                m.d[px] += state.eq(_State.IDLE)
            with m.Switch(state):
                with m.Case(_State.CONTROL):
                    shifted = Mux(nibbles < 9, Cat(kind, shift[:32]), shift)
                    m.d[px] += shift.eq(shifted)
                    with m.If(nibbles < 9):
                        m.d[px] += nibbles.eq(nibbles + 1)
                    with m.If(i.endofpacket & (nibbles >= 8)):
                        m.d[px] += [c_interlace.eq(shifted[:4]), c_height.eq(shifted[4:20]),
                                    c_width.eq(shifted[20:36]), c_seen.eq(1)]
                with m.Case(_State.VIDEO):
                    word = Signal(video_layout(p))
                    m.d.comb += [
                        word.pixel.eq(i.data), word.sof.eq(first), word.eol.eq(line_end),
                        word.eof.eq(i.endofpacket),
                        fifo.w_data.eq(word), fifo.w_en.eq(1),
                    ]
                    m.d[px] += first.eq(0)
                    with m.If(line_end):
                        m.d[px] += [x.eq(0), y.eq(y + 1)]
                    with m.Else():
                        m.d[px] += x.eq(x + 1)
                    with m.If(i.endofpacket):
                        m.d[px] += mismatches.eq(mismatches + ~frame_end)

        # -- the counters into the sync domain -----------------------------------
        seen = Cat(c_width, c_height, c_interlace, c_seen, overflow, mismatches, skipped)
        m.submodules.status_cdc = status_cdc = _Mirror(len(seen), i_domain=px, o_domain="sync")
        m.d.comb += status_cdc.i.eq(seen)
        fields = [status.width, status.height, status.interlace, status.control,
                  status.overflow, status.mismatches, status.skipped]
        start = 0
        for value in fields:
            m.d.comb += value.eq(status_cdc.o[start:start + len(value)])
            start += len(value)
        return m
