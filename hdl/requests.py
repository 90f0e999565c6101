"""Feature calculation requests: check a rectangle and find its quadrants.

A request is two inclusive corners (r0, c0), (r1, c1) and a tag that comes
back with its result. The checker gives the RequestError code of docs/spec.md
section 5 (OUT_OF_FRAME, INVERTED, TOO_LARGE, in that order) against the
current frame size, and the four quadrants as half-open row / column bounds:
rows split at rm = r0 + M//2, columns at cm = c0 + N//2. One request per
cycle, latency 1.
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
        The size of the frame the requests are about.
    """

    latency = 1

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
        rows = Signal(p.row_bits + 1)
        cols = Signal(p.col_bits + 1)
        m.d.comb += [rows.eq(req.r1 - req.r0 + 1), cols.eq(req.c1 - req.c0 + 1)]
        rm, cm = req.r0 + (rows >> 1), req.c0 + (cols >> 1)

        error = Signal(2)
        outside = (req.r0 >= self.height) | (req.r1 >= self.height) | \
                  (req.c0 >= self.width) | (req.c1 >= self.width)
        inverted = (req.r1 < req.r0) | (req.c1 < req.c0)
        too_large = (rows - (rows >> 1) > p.max_quadrant) | (cols - (cols >> 1) > p.max_quadrant)
        first_code(m, error, [(outside, RequestError.OUT_OF_FRAME),
                              (inverted, RequestError.INVERTED),
                              (too_large, RequestError.TOO_LARGE)])

        m.d.comb += self.i.ready.eq(~self.o.valid | self.o.ready)
        with m.If(self.i.valid & self.i.ready):
            out = self.o.payload
            bounds = [(req.r0, rm, req.c0, cm), (req.r0, rm, cm, req.c1 + 1),
                      (rm, req.r1 + 1, req.c0, cm), (rm, req.r1 + 1, cm, req.c1 + 1)]
            m.d.sync += [self.o.valid.eq(1), out.error.eq(error), out.tag.eq(req.tag)]
            for q, (ra, rb, ca, cb) in enumerate(bounds):
                m.d.sync += [out.quadrants[q].ra.eq(ra), out.quadrants[q].rb.eq(rb),
                             out.quadrants[q].ca.eq(ca), out.quadrants[q].cb.eq(cb)]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m
