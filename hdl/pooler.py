"""Feature pooling over a frame held in internal memory.

PFVs come in as the FeatureExtractor makes them (pixel tag with row and col)
and are written at row * max_width + col; the item marked `last` (without
`error`) sets the frame size the requests are checked against. Requests
(two inclusive corners and a tag) go through RequestChecker and
QuadrantSummer, and each gets one result: its FV, or FV = 0 with its error
code. A request FIFO of `request_depth` entries (block RAM) takes requests
while the summer works: one per cycle until it is full. Requests read the memory as it is: issue them once the frame they are
about has been written (its `last` item taken).

This holds a whole frame of K-bit words (max_width * max_height of them): for
the paper's 640 x 512 frames, the external memory and an R-line band take
its place.
"""

from amaranth.hdl import Module, unsigned
from amaranth.lib import fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from .layouts import pfv_layout, pixel_tag_layout, request_layout, result_layout
from .banked_ram import BankedRam
from .requests import RequestChecker
from .summation import QuadrantSummer

__all__ = ["FramePooler"]


class FramePooler(wiring.Component):
    """PFVs and requests in, feature vectors out.

    Members
    -------
    pfv : In(stream.Signature(pfv_layout(params, pixel_tag_layout(params))))
        The PFV stream of a frame (FeatureExtractor.o); always ready.
    i : In(stream.Signature(request_layout(params, tag)))
        Requests.
    o : Out(stream.Signature(result_layout(params, tag)))
        Results, in request order.
    level : Out
        Requests waiting in the FIFO.
    width, height : Out
        The size of the last frame written completely.
    """

    # cycles from a request's transfer to the summer starting on it, when idle:
    # the FIFO's two (write, buffered read) and the checker's one
    request_latency = 2 + RequestChecker.latency

    def __init__(self, params, *, tag=unsigned(0), init=None, size=(0, 0)):
        if params.pooling != "summer":
            raise ValueError(f"pooling = {params.pooling!r} is not supported by the FramePooler: "
                             f"allowed 'summer' (integral vectors pool the band: BandPooler)")
        self.params = params
        self._tag, self._init, self._size = tag, init, size
        self._summer = QuadrantSummer(params, tag=tag)
        super().__init__({
            "pfv": In(stream.Signature(pfv_layout(params, pixel_tag_layout(params)))),
            "i": In(stream.Signature(request_layout(params, tag))),
            "o": Out(stream.Signature(result_layout(params, tag))),
            "level": Out(range(params.request_depth + 1)),
            "width": Out(range(params.max_width + 1), init=size[0]),
            "height": Out(range(params.max_height + 1), init=size[1]),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        m.submodules.memory = memory = BankedRam(p.max_width * p.max_height, p.num_fields,
                                                 p.sum_lanes, init=self._init)
        m.submodules.check = check = RequestChecker(p, tag=self._tag)
        m.submodules.summer = summer = self._summer
        m.submodules.requests = requests = fifo.SyncFIFOBuffered(
            width=len(self.i.payload.as_value()), depth=p.request_depth)
        m.d.comb += [requests.w_data.eq(self.i.payload), requests.w_en.eq(self.i.valid),
                     self.i.ready.eq(requests.w_rdy),
                     check.i.payload.eq(requests.r_data), check.i.valid.eq(requests.r_rdy),
                     requests.r_en.eq(check.i.ready)]
        wiring.connect(m, check.o, summer.i)
        m.d.comb += self.level.eq(requests.level)
        wiring.connect(m, summer.o, wiring.flipped(self.o))
        m.d.comb += [check.width.eq(self.width), check.height.eq(self.height)]
        wiring.connect(m, summer.rd, memory.rd)

        wr = memory.wr
        item, tag = self.pfv.payload, self.pfv.payload.tag
        m.d.comb += [self.pfv.ready.eq(1), wr.addr.eq(tag.row * p.max_width + tag.col),
                     wr.data.eq(item.pfv), wr.en.eq(self.pfv.valid & ~tag.error)]
        with m.If(self.pfv.valid & tag.last & ~tag.error):
            m.d.sync += [self.width.eq(tag.col + 1), self.height.eq(tag.row + 1)]
        return m
