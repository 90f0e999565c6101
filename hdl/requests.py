"""Feature calculation requests: check a rectangle and find its quadrants.

A request is two inclusive corners (r0, c0), (r1, c1) and a tag that comes
back with its result. The checker gives the RequestError code of docs/spec.md
section 5 (OUT_OF_FRAME, INVERTED, TOO_LARGE, in that order) against the
current frame size, and the four quadrants as half-open row / column bounds:
rows split at rm = r0 + M//2, columns at cm = c0 + N//2 (M = r1 - r0 + 1
rows, N = c1 - c0 + 1 columns).

Two registered stages, one request per cycle, latency 2:

    stage 1   M, N, r1 + 1, c1 + 1 and the compares against the frame size
              (taken on the cycle the request is: the size it is checked
              against is the one beside it) and of the corners
    stage 2   TOO_LARGE (ceil(M/2) > max_quadrant, i.e. M > 2 * max_quadrant),
              the error priority, rm and cm: the output register

A stall stops both stages together only when both hold a request (a bubble
is filled): `i.ready = ~(stage 1 full) | ~o.valid | o.ready`.
"""

from amaranth.hdl import Module, Signal, unsigned
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from ..spec import RequestError
from .arith import first_code
from .layouts import checked_layout, request_layout

__all__ = ["RequestChecker"]


class RequestChecker(wiring.Component):
    """Request in, error code and quadrant bounds out.

    Members
    -------
    i : In(stream.Signature(request_layout(params, tag)))
    o : Out(stream.Signature(checked_layout(params, tag)))
    width, height : In
        The size of the frame the requests are about, read on the cycle a
        request is taken.
    """

    latency = 2

    def __init__(self, params, *, tag=unsigned(0)):
        self.params = params
        super().__init__({
            "i": In(stream.Signature(request_layout(params, tag))),
            "o": Out(stream.Signature(checked_layout(params, tag))),
            "width": In(range(params.max_width + 1)),
            "height": In(range(params.max_height + 1)),
        })

    def elaborate(self, platform):
        m = Module()
        p, req = self.params, self.i.payload

        # -- stage 1: sizes, ends and the compares ------------------------------------
        held = Signal()                              # stage 1 holds a request
        r0, c0 = Signal(p.row_bits), Signal(p.col_bits)
        r_end, c_end = Signal(p.row_bits + 1), Signal(p.col_bits + 1)      # r1 + 1, c1 + 1
        rows, cols = Signal(p.row_bits + 1), Signal(p.col_bits + 1)
        outside, inverted = Signal(), Signal()
        tag = Signal.like(req.tag)
        advance = ~self.o.valid | self.o.ready       # stage 2 takes what stage 1 holds
        m.d.comb += self.i.ready.eq(~held | advance)
        with m.If(self.i.ready):
            m.d.sync += [
                held.eq(self.i.valid), r0.eq(req.r0), c0.eq(req.c0), tag.eq(req.tag),
                r_end.eq(req.r1 + 1), c_end.eq(req.c1 + 1),
                rows.eq(req.r1 - req.r0 + 1), cols.eq(req.c1 - req.c0 + 1),
                outside.eq((req.r0 >= self.height) | (req.r1 >= self.height) |
                           (req.c0 >= self.width) | (req.c1 >= self.width)),
                inverted.eq((req.r1 < req.r0) | (req.c1 < req.c0)),
            ]

        # -- stage 2: the code and the quadrant bounds --------------------------------
        error = Signal(2)
        too_large = (rows > 2 * p.max_quadrant) | (cols > 2 * p.max_quadrant)
        first_code(m, error, [(outside, RequestError.OUT_OF_FRAME),
                              (inverted, RequestError.INVERTED),
                              (too_large, RequestError.TOO_LARGE)])
        rm, cm = r0 + (rows >> 1), c0 + (cols >> 1)
        bounds = [(r0, rm, c0, cm), (r0, rm, cm, c_end),
                  (rm, r_end, c0, cm), (rm, r_end, cm, c_end)]
        out = self.o.payload
        with m.If(advance):
            m.d.sync += [self.o.valid.eq(held), out.error.eq(error), out.tag.eq(tag)]
            for q, (ra, rb, ca, cb) in enumerate(bounds):
                m.d.sync += [out.quadrants[q].ra.eq(ra), out.quadrants[q].rb.eq(rb),
                             out.quadrants[q].ca.eq(ca), out.quadrants[q].cb.eq(cb)]
        return m
