"""Feature pooling through external memory and an R-line band (the paper's Fig. 4a).

PFVs come in as the FeatureExtractor makes them and are written to one of two
frame buffers in external memory (hdl.pfv_writer); the band (hdl.band) reads
lines back into internal RAM, and the summer reads the band. Requests come in
groups, one group per frame in frame order: the request with `last` set ends
the group of its frame. A group is served while its frame is still coming
in: a request waits until its rows have been written (or the frame is
complete), is checked against the frame (RequestChecker; the height so far is
enough once its rows are in), and is summed once the band holds its rows.

The address calculator moves the band for the request at the head:
  rows above the band, or below the lines fetched so far: rebase the band at
    the request's top row (after the summer and the fetcher are idle);
  top row below the band's first line: slide the band down to it once the
    summer is idle;
then waits until the band holds the request's last row. Requests sorted by
their top row therefore fetch each line once, and the band runs ahead by
R - (rows of the request) lines while the summer works. After a group's last
request the band is emptied and the frame's buffer released: frame f + 2 is
written over it only then (the PFV stream is held until that).

Cycles of a request whose rows are in the band: summer_cycles, back to back.
A slide that needs d lines not yet fetched adds about d * width cycles and
the memory's latency (model.store.band_cycles gives them exactly for a
memory without wait states). Legal: everything CoreParams allows.
"""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import data, fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from .avalon import AvalonArbiter, avalon_master_signature
from .band import PfvBand
from .layouts import group_tag_layout, pfv_layout, pixel_tag_layout, request_layout, result_layout
from .pfv_writer import PfvWriter, frame_state_signature
from .requests import RequestChecker
from .summation import QuadrantSummer

__all__ = ["BandPooler"]


class BandPooler(wiring.Component):
    """PFVs and requests in, feature vectors out, through external memory.

    Members
    -------
    pfv : In(stream.Signature(pfv_layout(params, pixel_tag_layout(params))))
    i : In(stream.Signature(request_layout(params, group_tag_layout(tag))))
    o : Out(stream.Signature(result_layout(params, group_tag_layout(tag))))
        Results in request order, with the request's tag.
    mem : Out(avalon_master_signature(params))
        The external memory.
    level : Out
        Requests waiting in the FIFO.
    groups : Out(16)
        Groups finished (frames released), wraps.
    """

    def __init__(self, params, *, tag=unsigned(0)):
        self.params, self._tag = params, group_tag_layout(tag)
        super().__init__({
            "pfv": In(stream.Signature(pfv_layout(params, pixel_tag_layout(params)))),
            "i": In(stream.Signature(request_layout(params, self._tag))),
            "o": Out(stream.Signature(result_layout(params, self._tag))),
            "mem": Out(avalon_master_signature(params)),
            "level": Out(range(params.request_depth + 1)),
            "groups": Out(16),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        m.submodules.writer = writer = PfvWriter(p)
        m.submodules.band = band = PfvBand(p)
        m.submodules.arbiter = arbiter = AvalonArbiter(p)
        m.submodules.check = check = RequestChecker(p, tag=self._tag)
        m.submodules.summer = summer = QuadrantSummer(p, tag=self._tag, band_lines=p.band_lines)
        m.submodules.requests = requests = fifo.SyncFIFOBuffered(
            width=len(self.i.payload.as_value()), depth=p.request_depth)

        wiring.connect(m, wiring.flipped(self.pfv), writer.pfv)
        wiring.connect(m, writer.bus, arbiter.writer)
        wiring.connect(m, band.bus, arbiter.reader)
        wiring.connect(m, arbiter.bus, wiring.flipped(self.mem))
        wiring.connect(m, summer.rd, band.rd)
        wiring.connect(m, summer.o, wiring.flipped(self.o))
        m.d.comb += [requests.w_data.eq(self.i.payload), requests.w_en.eq(self.i.valid),
                     self.i.ready.eq(requests.w_rdy), self.level.eq(requests.level),
                     summer.lo.eq(band.lo), summer.lo_slot.eq(band.lo_slot),
                     writer.released.eq(self.groups)]

        def frame_of(group):
            """(buffer state, available) of the frame of a group."""
            state = frame_state_signature(p).flip().create()
            for name in ("rows", "width", "complete"):
                pick = [getattr(writer.buffers[b], name) for b in (0, 1)]
                m.d.comb += getattr(state, name).eq(Mux(group[0], pick[1], pick[0]))
            ahead = Signal(16)
            m.d.comb += ahead.eq(writer.started - group)
            return state, (ahead == 1) | (ahead == 2)

        self._check(m, requests, check, frame_of)
        self._dispatch(m, check, summer, band, frame_of)
        return m

    def _check(self, m, requests, check, frame_of):
        """The head request waits for its rows of its frame, then is checked."""
        p = self.params
        group = Signal(16)                             # of the request at the FIFO's head
        head = data.View(request_layout(p, self._tag), requests.r_data)
        state, available = frame_of(group)
        bottom = Mux(head.r1 > head.r0, head.r1, head.r0)
        known = available & (state.complete | (state.rows > bottom))
        m.d.comb += [check.i.payload.eq(head), check.i.valid.eq(requests.r_rdy & known),
                     requests.r_en.eq(check.i.ready & known),
                     check.width.eq(state.width), check.height.eq(state.rows)]
        with m.If(check.i.valid & check.i.ready & head.tag.last):
            m.d.sync += group.eq(group + 1)

    def _dispatch(self, m, check, summer, band, frame_of):
        """The address calculator: move the band, hand requests to the summer."""
        req = check.o.payload
        top, bottom = req.quadrants[0].ra, req.quadrants[2].rb       # rows top..bottom-1
        state, available = frame_of(self.groups)
        closing = Signal()                             # after a group's last request
        quiet = ~summer.reading & band.idle
        m.d.comb += [band.frame.rows.eq(state.rows), band.frame.width.eq(state.width),
                     band.frame.complete.eq(state.complete), band.available.eq(available),
                     band.buffer.eq(self.groups[0]), summer.i.payload.eq(req)]

        # the address calculator's decisions, as plain expressions (defined from
        # cycle 0 in every simulator)
        good = check.o.valid & ~closing & (req.error == 0)
        outside = good & ((top < band.lo) | (top > band.issued))     # rebase the band
        below = good & ~outside & (top > band.lo)                      # slide it down
        ready = check.o.valid & ~closing & ~outside & ~below & (
            (req.error != 0) | (bottom <= band.filled))
        m.d.comb += [band.hold.eq(closing | outside),
                     band.rebase.eq((closing | outside) & quiet),
                     band.slide.eq(below & ~summer.reading),
                     band.to.eq(Mux(closing, 0, top)),
                     summer.i.valid.eq(ready), check.o.ready.eq(ready & summer.i.ready)]
        with m.If(closing & quiet):
            m.d.sync += [closing.eq(0), self.groups.eq(self.groups + 1)]
        with m.If(ready & summer.i.ready & req.tag.last):
            m.d.sync += closing.eq(1)
