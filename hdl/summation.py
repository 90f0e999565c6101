"""Feature summation: the 4K-element FV of a checked request (docs/spec.md §5).

For each quadrant in turn, the PFVs of its pixels are read from a PFV memory,
`sum_lanes` pixels of a row per cycle through one banked read port
(hdl.banked_ram; the paper reads two through a dual-ported RAM), and counted
into K accumulators saturating at 2^fv_bits - 1; the quadrant's counts then
move into its quarter of the result. Pixel (r, c) is at address r * stride + c
(stride = max_width), or, reading a band of `band_lines` lines (hdl.band), at
slot(r) * stride + c with slot(r) = lo_slot + r - lo mod band_lines, lo and
lo_slot held while `reading`. A request with an error code is answered with
that code and FV = 0, walked as four empty quadrants (so that the result
register needs no clearing logic).

Cycles per request, from its acceptance to its result being valid (L = sum_lanes):
    2 + sum over the 4 quadrants of (rows * ceil(cols / L) + 1)
(an empty quadrant counts 1, so a request with an error takes 6), and the next
request is taken on the cycle its predecessor's result is. Legal: everything
CoreParams allows.
"""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import column_counts
from .banked_ram import banked_read_signature
from .layouts import checked_layout, result_layout

__all__ = ["QuadrantSummer", "pfv_read_signature", "summer_cycles"]


def pfv_read_signature(params):
    """The summer's read port of a BankedRam of PFVs: sum_lanes words a cycle."""
    return banked_read_signature(params.max_width * params.max_height, params.num_fields,
                                 params.sum_lanes)


def summer_cycles(quadrant_sizes, lanes):
    """The cycle model: cycles from accepting a request to its result, for
    [(rows, cols)] of its four quadrants (None for a request with an error),
    counting `lanes` pixels a cycle."""
    if quadrant_sizes is None:
        quadrant_sizes = [(0, 0)] * 4
    return 2 + sum(rows * -(-cols // lanes) + 1 if rows and cols else 1
                   for rows, cols in quadrant_sizes)


class QuadrantSummer(wiring.Component):
    """Checked requests in, feature vectors out.

    Members
    -------
    i : In(stream.Signature(checked_layout(params, tag)))
    o : Out(stream.Signature(result_layout(params, tag)))
    rd : Out(pfv_read_signature(params))
        The read port of the PFV memory (a BankedRam).
    reading : Out(1)
        A request's reads are under way.
    lo, lo_slot : In (with band_lines)
        The band's first line and its slot.
    """

    def __init__(self, params, *, tag=unsigned(0), band_lines=None):
        self.params, self.band_lines = params, band_lines
        members = {
            "i": In(stream.Signature(checked_layout(params, tag))),
            "o": Out(stream.Signature(result_layout(params, tag))),
            "rd": Out(pfv_read_signature(params)),
            "reading": Out(1),
        }
        if band_lines is not None:
            members |= {"lo": In(range(params.max_height + 1)), "lo_slot": In(range(band_lines))}
        super().__init__(members)

    def _slot(self, m, row):
        """The memory row of frame row `row`: itself, or its band slot."""
        if self.band_lines is None:
            return row
        slot = Signal(range(2 * self.band_lines))
        m.d.comb += slot.eq(self.lo_slot + (row - self.lo))
        return Mux(slot >= self.band_lines, slot - self.band_lines, slot)

    def elaborate(self, platform):
        m = Module()
        p = self.params
        k, stride, top, lanes = p.num_fields, p.max_width, p.fv_max, p.sum_lanes
        req = Signal.like(self.i.payload)
        quad = req.quadrants
        q = Signal(range(5))               # quadrant being read; 4 = all done
        r = Signal(p.row_bits + 1)
        c = Signal(p.col_bits + 1)
        base = Signal(range(stride * (p.max_height + 1)))
        slot = Signal(range(p.max_height + 1))         # memory row of row r
        last_slot = p.max_height if self.band_lines is None else self.band_lines - 1
        running = self.reading
        acc = Signal(data.ArrayLayout(unsigned(p.fv_bits), k))
        # what the reads of the last cycle bring: a quadrant end
        finish, finish_q = Signal(), Signal(2)

        ra, rb, ca, cb = (Signal(p.row_bits + 1), Signal(p.row_bits + 1),
                          Signal(p.col_bits + 1), Signal(p.col_bits + 1))
        with m.Switch(q):
            for n in range(4):
                with m.Case(n):
                    m.d.comb += [ra.eq(quad[n].ra), rb.eq(quad[n].rb),
                                 ca.eq(quad[n].ca), cb.eq(quad[n].cb)]
        empty = (ra >= rb) | (ca >= cb) | (req.error != 0)

        o_free = ~self.o.valid | self.o.ready
        m.d.comb += self.i.ready.eq(~running & ~finish & o_free)
        with m.If(self.i.valid & self.i.ready):
            first = self.i.payload.quadrants[0]
            start = self._slot(m, first.ra)
            m.d.sync += [req.eq(self.i.payload), running.eq(1), q.eq(0), r.eq(first.ra),
                         c.eq(first.ca), slot.eq(start), base.eq(start * stride),
                         self.o.valid.eq(0)]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)

        # issue the reads of this cycle
        row_end = c + lanes >= cb
        reads = running & ~empty & (r < rb)
        m.d.comb += [self.rd.addr.eq(base + c),
                     self.rd.count.eq(Mux(reads, Mux(row_end, cb - c, lanes), 0))]
        m.d.sync += finish.eq(0)
        with m.If(running):
            with m.If(empty | (r >= rb)):
                m.d.sync += [finish.eq(1), finish_q.eq(q)]
                nxt = q + 1
                with m.If(q == 3):
                    m.d.sync += running.eq(0)
                with m.Else():
                    with m.Switch(q):
                        for n in range(3):
                            with m.Case(n):
                                start = self._slot(m, quad[n + 1].ra)
                                m.d.sync += [r.eq(quad[n + 1].ra), c.eq(quad[n + 1].ca),
                                             slot.eq(start), base.eq(start * stride)]
                m.d.sync += q.eq(nxt)
            with m.Else():
                with m.If(row_end):
                    m.d.sync += [c.eq(ca), r.eq(r + 1)]
                    with m.If(slot == last_slot):
                        m.d.sync += [slot.eq(0), base.eq(0)]
                    with m.Else():
                        m.d.sync += [slot.eq(slot + 1), base.eq(base + stride)]
                with m.Else():
                    m.d.sync += c.eq(c + lanes)

        # count what arrived; at a quadrant's end move the counts into the result
        words = [self.rd.data[b] & self.rd.mask[b].replicate(k) for b in range(lanes)]
        arrived = column_counts(m, words)                # per field, of this cycle's pixels
        counted = Signal(data.ArrayLayout(unsigned(p.fv_bits), k))
        for j in range(k):
            total = acc[j] + arrived[j]
            m.d.comb += counted[j].eq(Mux(total > top, top, total) if p.fv_saturates else total)
        fv_bits = len(counted.as_value())
        fv = self.o.payload.fv.as_value()
        with m.If(finish):
            m.d.sync += acc.eq(0)
            with m.Switch(finish_q):
                for n in range(4):
                    with m.Case(n):
                        m.d.sync += fv[n * fv_bits:(n + 1) * fv_bits].eq(counted)
            with m.If(finish_q == 3):
                m.d.sync += [self.o.valid.eq(1), self.o.payload.error.eq(req.error),
                             self.o.payload.tag.eq(req.tag)]
        with m.Else():
            m.d.sync += acc.eq(counted)
        return m
