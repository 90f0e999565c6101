"""Feature summation: the 4K-element FV of a checked request (docs/spec.md §5).

For each quadrant in turn, the PFVs of its pixels are read from a PFV memory,
`sum_lanes` pixels of a row per cycle through one banked read port
(hdl.banked_ram; the paper reads two through a dual-ported RAM), and counted
into K accumulators; at the quadrant's last read its counts, saturated at
2^fv_bits - 1, move into the result. Pixel (r, c) is at address r * stride
+ c (stride = max_width), or, reading a band of `band_lines` = R lines
(hdl.band), at slot(r) * stride + c with slot(r) = lo_slot + r - lo mod R,
lo and lo_slot as they are on the cycle the request is taken. A request with
an error code is answered with that code and FV = 0, walked as four empty
quadrants (so that the result register needs no clearing logic).

A pipeline, one request at a time (L = sum_lanes, M = BankedRam.latency =
4; B = the request's reads), with one carry chain at most on any cycle (a
sum of three goes through a carry-save level first):
  cycle 0: the request is taken; each quadrant's rows, columns and
    emptiness registered, and its first row: ra, or in a band lo_slot + ra
    - lo and that minus R;
  cycle 1: each quadrant's first address slot(ra) * stride + ca (shifts and
    adds, no multiplier; in a band both candidates, then the right one),
    whether a row takes one read, whether the quadrant does;
  cycle 2: the first quadrant's first read is loaded into the walker;
  cycles 3 .. 2 + B: the walker issues a read a cycle from its registers
    (its decisions made a cycle ahead): L pixels of a row, fewer at the
    row's end, rows * ceil(cols / L) reads a quadrant, or one read of nothing
    for an empty quadrant; a row starts at the address of the row above plus
    stride (in a band at ca after slot R - 1), a quadrant at its address of
    cycle 1, right after the quadrant before it;
  cycle t + M, for a read on cycle t: its words (the lanes without one read
    0, so no mask is needed) through a bit-plane compressor tree for each
    half of the lanes, the counts per field registered;
  cycle t + M + 1: the K accumulators add both halves' counts; after a
    quadrant's last read they restart at 0 and its sums, saturated, move
    into quarter 3 of the result while quarters 1 .. 3 move to 0 .. 2 (after
    the request's four quadrants, quarter q holds quadrant q), and after the
    request's last read the result is valid from the next cycle, 8 + B.
`reading` is high on cycles 1 .. 2 + B, from the cycle after the request is
taken to its last read's: the band must not move while it is (the memory
takes reads and writes a cycle after they are issued, so a write issued once
`reading` is low comes after every read).

Cycles per request, from its acceptance to its result being valid:
    8 + sum over the 4 quadrants of (rows * ceil(cols / L), or 1 if empty)
(3 + M + 1 beside the reads; a request with an error takes 12); `reading` is
low on the 5 cycles before the result, and the next request is taken on the
cycle its predecessor's result is.

With `strips` (pooling "integral"), requests on `x` are summed by the
integral-vector calculator (hdl.integral): taken as those on `i` are (when
`i` offers none), passed to it on `ext` on the same cycle, and not read
here; its strips come on `strip`, one a cycle, and take the place of the
first half's counts in the same accumulators (a strip's `last` and `end` as
a read's), so that the saturation and the 4K-element result are one copy
for both: LATENCY + B cycles of the calculator (7 + its B reads).
Legal: everything CoreParams allows.
"""

from amaranth.hdl import Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import column_counts, times_constant, tree_sum
from .banked_ram import BankedRam, banked_read_signature
from .layouts import checked_layout, iv_strip_signature, result_layout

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
    return QuadrantSummer.latency + sum(rows * -(-cols // lanes) if rows and cols else 1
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
        A request's reads are under way: the words it reads must not be
        written (the band must not move).
    lo, lo_slot : In (with band_lines)
        The band's first line and its slot, as they are on the cycle a
        request is taken.
    x : In(stream.Signature(checked_layout(params, tag))) (with strips)
        Requests summed by the integral-vector calculator (hdl.integral):
        taken as those on `i` are (one request at a time, `i` first), passed
        on `ext` in the same cycle, their sums brought by `strip`.
    ext : Out(stream.Signature(checked_layout(params, tag))) (with strips)
    strip : In(iv_strip_signature(params)) (with strips)
        Strips into the accumulators (no read is under way while they come).
    """

    # cycles from a request's acceptance to its result beside its B reads (on cycles
    # 3 .. 2 + B): the memory's M after the last, the counts, the accumulators
    latency = 3 + BankedRam.latency + 1

    def __init__(self, params, *, tag=unsigned(0), band_lines=None, strips=False):
        self.params, self.band_lines, self.strips = params, band_lines, strips
        members = {
            "i": In(stream.Signature(checked_layout(params, tag))),
            "o": Out(stream.Signature(result_layout(params, tag))),
            "rd": Out(pfv_read_signature(params)),
            "reading": Out(1),
        }
        if band_lines is not None:
            members |= {"lo": In(range(params.max_height + 1)), "lo_slot": In(range(band_lines))}
        if strips:
            members |= {"x": In(stream.Signature(checked_layout(params, tag))),
                        "ext": Out(stream.Signature(checked_layout(params, tag))),
                        "strip": In(iv_strip_signature(params))}
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        p = self.params
        k, stride, top, lanes = p.num_fields, p.max_width, p.fv_max, p.sum_lanes
        depth = p.max_width * p.max_height
        side_r, side_c = min(p.max_quadrant, p.max_height), min(p.max_quadrant, p.max_width)
        slots = p.max_height if self.band_lines is None else self.band_lines
        band = self.band_lines is not None

        # -- cycle 0: the request's quadrants, one carry chain deep ----------------------
        width = (2 * slots - 1).bit_length()
        bounds = data.StructLayout({
            "empty": 1, "rows": range(side_r + 1), "cols": range(side_c + 1),
            "ca": range(p.max_width + 1),
            # band: lo_slot + ra - lo (0 .. 2R - 1) and that - R; frame: ra
            **({"row": unsigned(width), "less": signed(width + 1)} if band else
               {"row": range(slots)})})
        raw = [Signal(bounds, name=f"bounds{n}") for n in range(4)]
        tag = Signal.like(self.i.payload.tag, name="tag")
        error = Signal.like(self.i.payload.error, name="error")
        busy, walking = Signal(name="busy"), Signal(name="walking")
        setup = Signal(2, name="setup")                          # cycles 1, 2
        o_free = ~self.o.valid | self.o.ready
        m.d.comb += [self.i.ready.eq(~busy & o_free),
                     self.reading.eq(setup.any() | walking)]
        m.d.sync += setup.eq(setup << 1)
        if self.strips:                  # taken when `i` is not offered, passed on at once
            free = ~busy & o_free & ~self.i.valid
            m.d.comb += [self.ext.payload.eq(self.x.payload),
                         self.ext.valid.eq(self.x.valid & free),
                         self.x.ready.eq(free & self.ext.ready)]
        with m.If(self.i.valid & self.i.ready):
            req = self.i.payload
            m.d.sync += [tag.eq(req.tag), error.eq(req.error), busy.eq(1), setup.eq(1),
                         self.o.valid.eq(0)]
            for n in range(4):
                b = req.quadrants[n]
                m.d.sync += [raw[n].empty.eq((b.ra >= b.rb) | (b.ca >= b.cb) | (req.error != 0)),
                             raw[n].rows.eq(b.rb - b.ra), raw[n].cols.eq(b.cb - b.ca),
                             raw[n].ca.eq(b.ca)]
                if band:                         # (three-operand sums: one carry chain)
                    m.d.sync += [raw[n].row.eq(self.lo_slot + b.ra - self.lo),
                                 raw[n].less.eq(self.lo_slot + b.ra - self.lo - slots)]
                else:
                    m.d.sync += raw[n].row.eq(b.ra)
        if self.strips:                  # a request of the calculator's: no reads here
            with m.Elif(self.x.valid & self.x.ready):
                m.d.sync += [tag.eq(self.x.payload.tag), error.eq(self.x.payload.error),
                             busy.eq(1), self.o.valid.eq(0)]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)

        # -- cycle 1: each quadrant's first slot and address, what its reads need -------
        quadrant = data.StructLayout({
            "empty": 1, "rows": range(side_r + 1), "one_row": 1, "cols": range(side_c + 1),
            "one_read": 1, "first_count": range(lanes + 1),       # of each of its rows
            "single": 1,                                          # one read in all
            "ca": range(p.max_width + 1), "addr": range(depth),
            **({"slot": range(slots), "at_end": 1} if band else {})})     # at_end: slot R - 1
        made = [Signal(quadrant, name=f"quadrant{n}") for n in range(4)]
        with m.If(setup[0]):
            for n in range(4):
                b, e = raw[n], made[n]
                if band:                         # both addresses, then the slot's
                    wrap, less = b.less >= 0, b.less.as_unsigned()[:width]
                    m.d.sync += [e.slot.eq(Mux(wrap, less, b.row)),
                                 e.at_end.eq(Mux(wrap, less == slots - 1, b.row == slots - 1)),
                                 e.addr.eq(Mux(wrap, times_constant(less, stride, b.ca),
                                               times_constant(b.row, stride, b.ca)))]
                else:
                    m.d.sync += e.addr.eq(times_constant(b.row, stride, b.ca))
                one_read, one_row = b.cols <= lanes, b.rows == 1
                m.d.sync += [e.empty.eq(b.empty), e.rows.eq(b.rows), e.one_row.eq(one_row),
                             e.cols.eq(b.cols), e.one_read.eq(one_read),
                             e.first_count.eq(Mux(one_read, b.cols, lanes)),
                             e.single.eq(b.empty | (one_read & one_row)), e.ca.eq(b.ca)]

        # -- cycle 2: the first read into the walker; from cycle 3 a read a cycle --------
        cur = Signal(quadrant)           # the quadrant being read; addr: its row's first
        q = Signal(2)
        addr, count = self.rd.addr, self.rd.count
        left = Signal(range(side_c + 1))           # columns of the row from this read on
        rows_left = Signal(range(side_r + 1))      # rows from this read's on
        last_row = Signal()                        # the read is on the quadrant's last row
        # what the walker does after this cycle's read, decided a cycle ahead (one-hot
        # registers, so that no decision is made in front of the wide multiplexers):
        # the next quadrant, the request's end, the next row, L columns on
        action = data.StructLayout({"next": 1, "stop": 1, "row": 1, "step": 1})
        act = Signal(action)
        last = act.next | act.stop                 # this read ends its quadrant

        # the walker's next flags, for the decision about the next read
        n_walking, n_last, n_row_end, n_final = (
            Signal(name=f"n_{name}") for name in ("walking", "last", "row_end", "final"))
        final = Signal()                           # the quadrant being read is the 4th
        m.d.comb += [n_walking.eq(0), n_last.eq(0), n_row_end.eq(0), n_final.eq(final)]
        m.d.sync += [act.next.eq(n_walking & n_last & ~n_final),
                     act.stop.eq(n_walking & n_last & n_final),
                     act.row.eq(n_walking & ~n_last & n_row_end),
                     act.step.eq(n_walking & ~n_last & ~n_row_end), final.eq(n_final)]

        def load(e, start):
            """The walker's next read: the first of quadrant e, from address start."""
            m.d.sync += [cur.eq(e), cur.addr.eq(start), addr.eq(start),
                         count.eq(Mux(e.empty, 0, e.first_count)), left.eq(e.cols),
                         rows_left.eq(e.rows), last_row.eq(e.one_row)]
            m.d.comb += [n_walking.eq(1), n_last.eq(e.single), n_row_end.eq(e.one_read)]

        # the quadrants after the one being read, next first
        queue = [Signal(quadrant, name=f"next{n}") for n in range(1, 4)]
        with m.If(setup[1]):
            load(made[0], made[0].addr)
            m.d.sync += [walking.eq(1), q.eq(0)] + [e.eq(f) for e, f in zip(queue, made[1:])]
            m.d.comb += n_final.eq(0)
        with m.Elif(act.next):
            load(queue[0], queue[0].addr)
            m.d.sync += [q.eq(q + 1), queue[0].eq(queue[1]), queue[1].eq(queue[2])]
            m.d.comb += n_final.eq(q == 2)
        with m.Elif(act.stop):
            m.d.sync += [walking.eq(0), count.eq(0)]
        with m.Elif(act.row):
            if band:
                wrap = cur.at_end
                row_addr = Mux(wrap, cur.ca, cur.addr + stride)
                m.d.sync += [cur.slot.eq(Mux(wrap, 0, cur.slot + 1)),
                             cur.at_end.eq(Mux(wrap, slots == 1, cur.slot == slots - 2))]
            else:
                row_addr = cur.addr + stride
            m.d.sync += [addr.eq(row_addr), cur.addr.eq(row_addr),
                         count.eq(cur.first_count), left.eq(cur.cols),
                         rows_left.eq(rows_left - 1), last_row.eq(rows_left == 2)]
            m.d.comb += [n_walking.eq(1), n_last.eq(cur.one_read & (rows_left == 2)),
                         n_row_end.eq(cur.one_read)]
        with m.Elif(act.step):
            rest, ends = left - lanes, left <= 2 * lanes
            m.d.sync += [addr.eq(addr + lanes), left.eq(rest),
                         count.eq(Mux(ends, rest, lanes))]
            m.d.comb += [n_walking.eq(1), n_last.eq(ends & last_row), n_row_end.eq(ends)]

        # what each read brings, M + 1 cycles on, to the accumulators: a quadrant's
        # last read, and the request's
        beat = data.StructLayout({"last": 1, "end": 1})
        issued = Signal(beat)
        m.d.comb += [issued.last.eq(last), issued.end.eq(act.stop)]
        stages = [issued]
        for n in range(BankedRam.latency + 1):
            stage = Signal(beat, name=f"beat{n}")
            m.d.sync += stage.eq(stages[-1])
            stages.append(stage)
        beat_in = stages[-1]
        if self.strips:                  # a strip's beat, on the cycle its counts are in
            strip_beat = Signal(beat)
            m.d.sync += [strip_beat.last.eq(self.strip.valid & self.strip.last),
                         strip_beat.end.eq(self.strip.valid & self.strip.end)]
            beat_in = Signal(beat)
            m.d.comb += beat_in.eq(stages[-1].as_value() | strip_beat.as_value())

        # -- M cycles after a read: the counts of each half of its lanes, then the
        # accumulators (the lanes without a word read 0: no masking) ------------------
        words = list(self.rd.data)
        halves = [words[:lanes // 2], words[lanes // 2:]] if lanes > 1 else [words]
        counts = []                                           # per half, per field
        for h, half in enumerate(halves):
            bits = column_counts(m, half, name=f"half{h}")
            if self.strips and h == 0:   # the first half's counts, or a strip
                regs = [Signal(max(len(c), p.iv_bits), name=f"count{h}_{j}")
                        for j, c in enumerate(bits)]
                m.d.sync += [r.eq(Mux(self.strip.valid, self.strip.data[j], c))
                             for j, (r, c) in enumerate(zip(regs, bits))]
            else:
                regs = [Signal(len(c), name=f"count{h}_{j}") for j, c in enumerate(bits)]
                m.d.sync += [r.eq(c) for r, c in zip(regs, bits)]
            counts.append(regs)

        # a quadrant's last read moves its counts into quarter 3 of the result, quarters
        # 1 .. 3 to 0 .. 2: after the request's four, quarter q holds quadrant q
        exact = (side_r * side_c).bit_length()                # a quadrant's count, unsaturated
        fv = self.o.payload.fv
        for j in range(k):
            acc, total = Signal(exact, name=f"acc{j}"), Signal(exact, name=f"total{j}")
            m.d.comb += total.eq(tree_sum([acc] + [regs[j] for regs in counts]))
            # cleared after a quadrant's last read (a synchronous reset); zero counts
            # come while no read is under way
            m.d.sync += acc.eq(Mux(beat_in.last, 0, total))
            with m.If(beat_in.last):                          # saturated: total > top
                m.d.sync += fv[3 * k + j].eq(Mux(total[p.fv_bits:].any(), top, total))
                for n in range(3):
                    m.d.sync += fv[n * k + j].eq(fv[(n + 1) * k + j])
        with m.If(beat_in.end):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.error.eq(error),
                         self.o.payload.tag.eq(tag), busy.eq(0)]
        return m
