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

from amaranth.hdl import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from .avalon import AvalonArbiter, avalon_master_signature
from .band import PfvBand
from .integral import IntegralVectorCalculator
from .layouts import (checked_layout, group_tag_layout, pfv_layout, pixel_tag_layout,
                      request_layout, result_layout)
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
        integral = p.pooling == "integral"
        summer_tag = self._summer_tag() if integral else self._tag
        m.submodules.summer = summer = QuadrantSummer(p, tag=summer_tag, band_lines=p.band_lines,
                                                      strips=integral)
        m.submodules.requests = requests = fifo.SyncFIFOBuffered(
            width=len(self.i.payload.as_value()), depth=p.request_depth)

        wiring.connect(m, wiring.flipped(self.pfv), writer.pfv)
        wiring.connect(m, writer.bus, arbiter.writer)
        wiring.connect(m, band.bus, arbiter.reader)
        wiring.connect(m, arbiter.bus, wiring.flipped(self.mem))
        wiring.connect(m, summer.rd, band.rd)
        if not integral:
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
        if integral:
            self._dispatch_integral(m, check, summer, band, frame_of)
        else:
            self._dispatch(m, check, summer, band, frame_of)
        return m

    def _summer_tag(self):
        """The summer's tag with pooling "integral": a request's, or the cell
        row and place of a formation rectangle (hdl.integral)."""
        p = self.params
        return data.StructLayout({"req": self._tag, "form": 1, "row": unsigned(p.row_bits),
                                  "first": 1, "single": 1})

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

    def _dispatch_integral(self, m, check, summer, band, frame_of):
        """The address calculator of pooling "integral" (docs/spec.md section 5,
        "Integral pooling"): the band moves as in `_dispatch`; a request on the
        cell grid whose cell rows the ring does not hold has them formed by the
        summer first, then goes to the calculator through the summer (`x`),
        whose accumulators add its strips; every other request goes to the
        summer. The summer takes one request at a time, so the results come in
        request order."""
        p = self.params
        shift, half = p.iv_cell.bit_length() - 1, p.iv_cell // 2
        m.submodules.iv = iv = IntegralVectorCalculator(p, tag=self._summer_tag())
        wiring.connect(m, summer.ext, iv.i)
        wiring.connect(m, iv.strip, summer.strip)
        req = check.o.payload
        top, bottom = req.quadrants[0].ra, req.quadrants[2].rb       # rows top..bottom-1
        state, available = frame_of(self.groups)
        closing = Signal()
        quiet = ~summer.reading & band.idle
        m.d.comb += [band.frame.rows.eq(state.rows), band.frame.width.eq(state.width),
                     band.frame.complete.eq(state.complete), band.available.eq(available),
                     band.buffer.eq(self.groups[0])]

        good = check.o.valid & ~closing & (req.error == 0)
        outside = good & ((top < band.lo) | (top > band.issued))
        below = good & ~outside & (top > band.lo)
        ready = check.o.valid & ~closing & ~outside & ~below & (
            (req.error != 0) | (bottom <= band.filled))
        grid = (req.error == 0) & ~Cat(*(
            Cat(q.ra[:shift], q.rb[:shift], q.ca[:shift], q.cb[:shift]) for q in req.quadrants
        )).any()
        m.d.comb += [band.hold.eq(closing | outside),
                     band.rebase.eq((closing | outside) & quiet),
                     band.slide.eq(below & ~summer.reading),
                     band.to.eq(Mux(closing, 0, top))]

        # -- the cell rows in the ring: [max(f_lo, f_hi - iv_rows), f_hi) --------------
        f_lo, f_hi = Signal(p.row_bits + 1), Signal(p.row_bits + 1)
        forming, form_x = Signal(), Signal(p.col_bits + 1)
        outstanding = Signal(range(8))                  # formation sums not yet taken
        ga, gb = top >> shift, bottom >> shift
        held_lo = Mux(f_hi > f_lo + p.iv_rows, f_hi - p.iv_rows, f_lo)
        restart = (ga < held_lo) | (ga > f_hi)
        wanted = ready & grid & ~forming
        with m.If(wanted & restart):
            m.d.sync += [f_lo.eq(ga), f_hi.eq(ga)]
        with m.Elif(wanted & (f_hi < gb)):
            m.d.sync += [forming.eq(1), form_x.eq(0)]
        formed = wanted & ~restart & (f_hi >= gb) & (outstanding == 0)

        # -- the summer: a formation rectangle, or a request off the grid -------------
        cells = state.width >> shift
        single = form_x + 1 == cells
        ra, ca = f_hi << shift, (form_x - single) << shift       # a single: with its left cell
        cm, cb = ca + p.iv_cell, ca + 2 * p.iv_cell
        form_req = Signal(checked_layout(p, self._summer_tag()))
        bounds = [(ra, ra + half, ca, cm), (ra, ra + half, cm, cb),
                  (ra + half, ra + p.iv_cell, ca, cm), (ra + half, ra + p.iv_cell, cm, cb)]
        for q, (qa, qb, qc, qd) in enumerate(bounds):
            m.d.comb += [form_req.quadrants[q].ra.eq(qa), form_req.quadrants[q].rb.eq(qb),
                         form_req.quadrants[q].ca.eq(qc), form_req.quadrants[q].cb.eq(qd)]
        m.d.comb += [form_req.error.eq(0), form_req.tag.form.eq(1), form_req.tag.row.eq(f_hi),
                     form_req.tag.first.eq(form_x == 0), form_req.tag.single.eq(single)]
        plain = Signal(checked_layout(p, self._summer_tag()))
        m.d.comb += [plain.quadrants.eq(req.quadrants), plain.error.eq(req.error),
                     plain.tag.req.eq(req.tag)]
        to_summer = ready & ~grid
        m.d.comb += [summer.i.payload.eq(Mux(forming, form_req, plain)),
                     summer.i.valid.eq(forming | to_summer),
                     summer.x.payload.eq(plain), summer.x.valid.eq(formed)]
        sent = Signal()
        m.d.comb += sent.eq((to_summer & ~forming & summer.i.ready) | (formed & summer.x.ready))
        m.d.comb += check.o.ready.eq(sent)
        with m.If(forming & summer.i.ready):
            m.d.sync += form_x.eq(form_x + 2)
            with m.If(form_x + 2 >= cells):            # the pair, or the single, ends the row
                m.d.sync += [forming.eq(0), f_hi.eq(f_hi + 1)]
        taken = iv.form.valid & iv.form.ready
        m.d.sync += outstanding.eq(outstanding + (forming & summer.i.ready) - taken)

        # -- results: formation sums to the calculator, the others out ---------------
        out = summer.o.payload
        is_form = out.tag.form
        m.d.comb += [iv.form.payload.sums.eq(out.fv), iv.form.payload.row.eq(out.tag.row),
                     iv.form.payload.first.eq(out.tag.first),
                     iv.form.payload.single.eq(out.tag.single),
                     iv.form.valid.eq(summer.o.valid & is_form)]
        m.d.comb += [
            summer.o.ready.eq(Mux(is_form, iv.form.ready, self.o.ready)),
            self.o.valid.eq(summer.o.valid & ~is_form),
            self.o.payload.fv.eq(out.fv), self.o.payload.error.eq(out.error),
            self.o.payload.tag.eq(out.tag.req),
        ]
        with m.If(closing & quiet):
            m.d.sync += [closing.eq(0), self.groups.eq(self.groups + 1), f_lo.eq(0), f_hi.eq(0)]
        with m.If(sent & req.tag.last):
            m.d.sync += closing.eq(1)
