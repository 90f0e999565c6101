"""Take patch: W-1 line buffers and a W x W window over a framed pixel stream.

For every pixel of a frame, in raster order, one item: the pixel's W x W patch
(docs/spec.md section 1: rows r-A .. r-A+W-1) or, on the border, zeros with
`border` set; `first` on pixel (0, 0), `last` on pixel (H-1, X-1). The frame
size comes from the stream (model.video): any size from W x W up to
max_width x max_height, frames back to back. A malformed frame ends in one
item with `error` and `last`, is counted in `status`, and the stream is
dropped up to the next sof; the next frame is served normally.

Items lag the pixels by D = L*X + L (L = W-1-A) raster positions: the item of
pixel n - D leaves with pixel n, and the last D items (the bottom border) are
flushed after eof, one per cycle, while the input waits. One pixel per cycle;
latency 2 cycles from a pixel to its item. Legal: everything CoreParams allows.
"""

import enum

from amaranth.hdl import Cat, Const, Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from ..spec import VideoError
from .arith import first_code
from .layouts import patch_item_layout, patch_layout, video_layout, video_status_signature

__all__ = ["TakePatch"]


class _State(enum.Enum):
    IDLE = 0        # between frames, after a well-formed one
    DISCARD = 1     # dropping pixels up to the next sof
    FRAME = 2       # taking a frame's pixels
    FLUSH = 3       # emitting the bottom border after eof
    ABORT = 4       # emitting the error item of a malformed frame


class TakePatch(wiring.Component):
    """Line buffers and patch window.

    Members
    -------
    i : In(stream.Signature(video_layout(params)))
        Pixels with sof / eol / eof markers.
    o : Out(stream.Signature(patch_item_layout(params)))
        One item per output pixel: its patch and its tag.
    status : Out(video_status_signature(params))
        Frame and error counters, the last error code, and whether a frame is
        in progress.
    """

    latency = 2

    def __init__(self, params):
        self.params = params
        super().__init__({
            "i": In(stream.Signature(video_layout(params))),
            "o": Out(stream.Signature(patch_item_layout(params))),
            "status": Out(video_status_signature(params)),
        })

    @staticmethod
    def expected_cycles(params, width, height):
        """Cycles for one well-formed frame, pixels offered every cycle and the
        output always ready: a pixel per cycle, then the D-item flush, plus the
        latency."""
        lag = params.patch_lag
        return width * height + lag * width + lag + TakePatch.latency

    def elaborate(self, platform):
        m = Module()
        p = self.params
        w, lag = p.patch_size, p.patch_lag

        m.submodules.lines = lines = Memory(
            shape=data.ArrayLayout(unsigned(p.pixel_bits), w - 1), depth=p.max_width, init=[])
        rd, wr = lines.read_port(), lines.write_port()

        state = Signal(_State)
        after_abort = Signal(_State)
        x = Signal(range(p.max_width + 1))
        y = Signal(range(p.max_height + 1))
        width = Signal(range(p.max_width + 1))
        width_known = Signal()
        height = Signal(range(p.max_height + 1))
        orow = Signal(range(p.max_height))
        ocol = Signal(range(p.max_width))

        a_valid, a_emit, a_border = Signal(), Signal(), Signal()
        a_pixel = Signal(p.pixel_bits)
        a_x = Signal(range(p.max_width))
        window = Signal(patch_layout(p))

        px, o, status = self.i.payload, self.o, self.status
        o_free = ~o.valid | o.ready
        a_free = ~a_valid | o_free
        between = (state == _State.IDLE) | (state == _State.DISCARD)
        starting = between & px.sof
        framing = (state == _State.FRAME) | starting
        eol = px.eol | px.eof

        # -- malformed input, in the order of model.video ----------------------
        early_sof = (state == _State.FRAME) & px.sof
        too_large = (x >= p.max_width) | (y >= p.max_height)
        too_small = (~width_known & (px.eof | (eol & (x + 1 < w)))) | (px.eof & (y + 1 < w))
        wrong_eol = width_known & (eol != (x == width - 1))
        fault_code = Signal(3)
        first_code(m, fault_code, [(early_sof, VideoError.EARLY_SOF),
                                   (too_large, VideoError.TOO_LARGE),
                                   (too_small, VideoError.TOO_SMALL),
                                   (wrong_eol, Const(VideoError.SHORT_LINE) + ~eol)])
        faulty = fault_code != 0

        with m.If(framing):
            m.d.comb += self.i.ready.eq(a_free & ~early_sof)
        with m.Elif(between):
            m.d.comb += self.i.ready.eq(1)                      # stray pixels are dropped
        take = self.i.valid & self.i.ready & framing & ~faulty
        fault = self.i.valid & framing & faulty & (early_sof | a_free)
        stray = self.i.valid & (state == _State.IDLE) & ~px.sof

        def restart(next_state):
            m.d.sync += [state.eq(next_state), x.eq(0), y.eq(0), width_known.eq(0),
                         orow.eq(0), ocol.eq(0)]

        def count_error(code):
            m.d.sync += [status.errors.eq(status.errors + 1), status.last_error.eq(code)]

        # -- accept a pixel: read its column of the previous lines -------------
        m.d.comb += [rd.addr.eq(x), rd.en.eq(take)]
        with m.If(take):
            m.d.sync += [
                a_valid.eq(1), a_pixel.eq(px.pixel), a_x.eq(x),
                a_border.eq(~((y >= w - 1) & (x >= w - 1))),
                a_emit.eq((y > lag) | ((y == lag) & (x >= lag))),
            ]
            with m.If(starting):
                m.d.sync += state.eq(_State.FRAME)
            with m.If(eol):
                m.d.sync += [x.eq(0), y.eq(y + 1)]
                with m.If(~width_known):
                    m.d.sync += [width.eq(x + 1), width_known.eq(1)]
            with m.Else():
                m.d.sync += x.eq(x + 1)
            with m.If(px.eof):
                m.d.sync += [height.eq(y + 1), state.eq(_State.FLUSH)]
        with m.Elif(a_valid & o_free):
            m.d.sync += a_valid.eq(0)

        with m.If(fault):
            count_error(fault_code)
            m.d.sync += [state.eq(_State.ABORT),     # an early sof starts the next frame
                         after_abort.eq(Mux(early_sof, _State.IDLE, _State.DISCARD))]
        with m.If(stray):
            count_error(VideoError.NO_SOF)
            m.d.sync += state.eq(_State.DISCARD)

        # -- move the window, write the column back, emit the item -------------
        column = Cat(*[rd.data[r] for r in range(w - 1)], a_pixel)
        column = data.View(data.ArrayLayout(unsigned(p.pixel_bits), w), column)
        shifted = Signal(patch_layout(p))
        for r in range(w):
            for c in range(w):
                source = window[r * w + c + 1] if c < w - 1 else column[r]
                m.d.comb += shifted[r * w + c].eq(source)
        last_pixel = (orow == height - 1) & (ocol == width - 1)

        def emit(patch, first=0, last=0, border=1, error=0):
            m.d.sync += [
                o.valid.eq(1), o.payload.patch.eq(patch),
                o.payload.tag.row.eq(orow), o.payload.tag.col.eq(ocol),
                o.payload.tag.first.eq(first), o.payload.tag.last.eq(last),
                o.payload.tag.border.eq(border), o.payload.tag.error.eq(error),
            ]

        def advance_output():
            with m.If(ocol == width - 1):
                m.d.sync += [ocol.eq(0), orow.eq(orow + 1)]
            with m.Else():
                m.d.sync += ocol.eq(ocol + 1)

        loaded = Signal()
        with m.If(a_valid & o_free):
            m.d.sync += window.eq(shifted)
            m.d.comb += [wr.addr.eq(a_x), wr.data.eq(column[1:].as_value()), wr.en.eq(1)]
            with m.If(a_emit):
                m.d.comb += loaded.eq(1)
                emit(shifted.as_value() & ~a_border.replicate(len(shifted.as_value())),
                     first=(orow == 0) & (ocol == 0), border=a_border)
                advance_output()
        with m.Elif(~a_valid & o_free & (state == _State.FLUSH)):
            m.d.comb += loaded.eq(1)
            emit(0, last=last_pixel)
            advance_output()
            with m.If(last_pixel):
                m.d.sync += status.frames.eq(status.frames + 1)
                restart(_State.IDLE)
        with m.Elif(~a_valid & o_free & (state == _State.ABORT)):
            m.d.comb += loaded.eq(1)
            m.d.sync += [o.valid.eq(1), o.payload.eq(0), o.payload.tag.last.eq(1),
                         o.payload.tag.border.eq(1), o.payload.tag.error.eq(1)]
            restart(after_abort)
        with m.If(~loaded & o.ready):
            m.d.sync += o.valid.eq(0)

        m.d.comb += status.in_frame.eq(~between | a_valid)
        return m
