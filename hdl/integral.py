"""The integral-vector calculator (docs/spec.md section 5, "Integral pooling").

The paper's IV calculator, on a grid of c x c cells (c = iv_cell): within
cell row g, H[g, x] is the sum of the cells (g, 0) .. (g, x - 1), K entries
kept modulo 2^S (S = iv_bits), and a quadrant on the grid sums, over its cell
rows, (H[g, xb] - H[g, xa]) mod 2^S, exact because no strip of a quadrant
holds 2^S counts (model.integral is the reference). H lives in one RAM, a
ring of iv_rows cell rows (cell row g in slot g mod iv_rows) of iv_cols
entries: H[g, x] at word slot * iv_cols + x - 1 (H[g, 0] = 0 is not stored).

Two streams come in:

  form  the sums of the next one or two cells of a cell row, from x = 0
        (`first`) rightwards: the summer's FV of the c x 2c rectangle of
        cells x and x + 1, whose quadrants are the two cells' halves (cell x
        = q0 + q2, cell x + 1 = q1 + q3), written as H[g, x + 1] and
        H[g, x + 2]; or, `single`, a last odd cell x: the rectangle of cells
        x - 1 and x, of which only cell x is written. A word a cycle.
  i     checked requests on the grid (error 0, every quadrant bound a
        multiple of c; the pooler sends no other), from the summer, which
        owns them: the calculator answers each with its strips on `strip`,
        and the summer's accumulators add them up, saturate and give the FV
        (hdl.summation, `x`), in order with the summer's other requests.

Ordering: a request reads what the form items accepted before it wrote. A
form item is not taken while a request's reads are under way; a request is
not taken while a form item is offered or written.

Cycles: a form item is taken, then its words written one a cycle, so one
every 2 (single) or 3 (pair) cycles. A request of B = sum over its
quadrants of 2 * (rows / c) reads (two a cell row: H[g, xb], H[g, xa])
issues them on the B cycles after the one after its acceptance (its first
cell row's slot is formed from the request's registers); a read's address is
registered, the RAM read, the word registered as it comes out (no logic
after a block RAM read in its cycle), the strip (H[g, xb] - H[g, xa]) mod
2^S registered and sent: the request's last strip 5 + B cycles after its
acceptance, and the summer's result 2 cycles later (its counts register and
accumulators), 7 + B in all (LATENCY + B; `query_cycles` of model.integral);
the calculator takes the next request on the cycle after its last strip.
The RAM and the formation adders and strip subtractors are the
calculator's own; the K accumulators, their saturation and the 4K-element
result are the summer's (one copy in the core, no multiplexer of two
results). Legal: the CoreParams of pooling "integral" (a cell at most
max_quadrant, fv_bits holding half a cell).
"""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import data, memory, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import times_constant
from .layouts import checked_layout, iv_form_layout, iv_strip_signature

__all__ = ["IntegralVectorCalculator", "LATENCY"]

LATENCY = 7                 # cycles of a request beyond its reads, to the summer's result


class IntegralVectorCalculator(wiring.Component):
    """Integral vectors of cell rows in, the strips of on-grid requests out.

    Members
    -------
    form : In(stream.Signature(iv_form_layout(params)))
    i : In(stream.Signature(checked_layout(params, tag)))
    strip : Out(iv_strip_signature(params))
        Into the summer's `strip` (hdl.summation).
    """

    def __init__(self, params, *, tag=unsigned(0)):
        self.params, self._tag = params, tag
        super().__init__({
            "form": In(stream.Signature(iv_form_layout(params))),
            "i": In(stream.Signature(checked_layout(params, tag))),
            "strip": Out(iv_strip_signature(params)),
        })

    def cycles_for(self, quadrant_rows):
        """Cycles of a request whose quadrants have these rows (pixels)."""
        return LATENCY + sum(2 * (rows // self.params.iv_cell) for rows in quadrant_rows)

    def elaborate(self, platform):
        m = Module()
        p = self.params
        k_fields, s_bits, cols = p.num_fields, p.iv_bits, p.iv_cols
        shift = p.iv_cell.bit_length() - 1
        slot_bits = p.iv_rows.bit_length() - 1
        half_bits = (p.iv_cell ** 2 // 2).bit_length()   # a half cell's count, exact
        entry = data.ArrayLayout(unsigned(s_bits), k_fields)
        m.submodules.table = table = memory.Memory(shape=entry, depth=p.iv_rows * cols, init=[])
        wr, rd = table.write_port(), table.read_port(transparent_for=())

        def slot_base(row):
            """Word of H[row, 1]: (row mod iv_rows) * iv_cols, by shifts and adds (a
            multiplier block is slow without its registers)."""
            return times_constant(row[:slot_bits], cols) if slot_bits else 0

        # -- formation: H[g, x + 1] = H[g, x] + cell(g, x), a word a cycle ------------
        busy = Signal()                                # a request's reads are under way
        pending = Signal()                             # a request taken, its last strip not out
        cell = data.ArrayLayout(unsigned(half_bits + 1), k_fields)
        now, later = Signal(cell), Signal(cell)        # the cell of the next word, the one after
        writes = Signal(range(3))                      # words of the item still to write
        waddr = Signal.like(wr.addr)
        x_next = Signal(range(cols + 1))               # the next cell of the row
        run = Signal(entry)                            # H of the word last written
        fresh = Signal()                               # the next word starts its row
        item = self.form.payload
        take = self.form.valid & self.form.ready
        quarter = [item.sums[q * k_fields:(q + 1) * k_fields] for q in range(4)]
        left = [quarter[0][k][:half_bits] + quarter[2][k][:half_bits] for k in range(k_fields)]
        right = [quarter[1][k][:half_bits] + quarter[3][k][:half_bits] for k in range(k_fields)]
        # the item's cells are loaded on every cycle without writes, so that no enable
        # of their registers hangs on the handshake (taken: the words follow)
        idle = writes == 0
        for k in range(k_fields):
            m.d.sync += [now[k].eq(Mux(idle, Mux(item.single, right[k], left[k]), later[k])),
                         later[k].eq(Mux(idle, right[k], later[k]))]
        m.d.sync += fresh.eq(Mux(idle, take & item.first, 0))
        with m.If(take):
            x = Mux(item.first, 0, x_next)
            m.d.sync += [writes.eq(Mux(item.single, 1, 2)), waddr.eq(slot_base(item.row) + x),
                         x_next.eq(x + Mux(item.single, 1, 2))]
        word = Signal(entry)
        m.d.comb += [word[k].eq(Mux(fresh, 0, run[k]) + now[k]) for k in range(k_fields)]
        m.d.comb += [wr.addr.eq(waddr), wr.data.eq(word), wr.en.eq(~idle)]
        with m.If(~idle):
            m.d.sync += [run.eq(word), waddr.eq(waddr + 1), writes.eq(writes - 1)]

        # -- requests: two corner reads a cell row, the strips summed ---------------
        req = Signal(checked_layout(p, self._tag))
        m.d.comb += self.i.ready.eq(~pending & (writes == 0) & ~self.form.valid)
        q, phase = Signal(2), Signal()
        row = Signal(p.row_bits + 1 - shift)           # the cell row read
        base = Signal.like(rd.addr)                    # its word of H[row, 1]
        top_base, bottom_base = Signal.like(rd.addr), Signal.like(rd.addr)
        bounds = req.quadrants[q]
        setup = Signal()                               # the cycle after a request is taken
        m.d.sync += setup.eq(self.i.valid & self.i.ready)
        m.d.comb += self.form.ready.eq(~busy & ~setup & (writes == 0))
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [req.eq(self.i.payload), pending.eq(1)]
        with m.If(setup):                              # from the request's registers
            first = req.quadrants
            m.d.sync += [busy.eq(1), q.eq(0), phase.eq(0), row.eq(first[0].ra >> shift),
                         base.eq(slot_base(first[0].ra >> shift)),
                         top_base.eq(slot_base(first[0].ra >> shift)),
                         bottom_base.eq(slot_base(first[2].ra >> shift))]

        # stage 0: the address of H[row, xb] (phase 0) or H[row, xa] (phase 1)
        meta = data.StructLayout({"valid": 1, "phase": 1, "zero": 1, "last": 1, "final": 1,
                                  "q": 2})
        m0 = Signal(meta)
        xs = Mux(phase, bounds.ca, bounds.cb) >> shift
        last = phase & (row + 1 == bounds.rb >> shift)
        m.d.sync += [m0.valid.eq(busy), m0.phase.eq(phase), m0.zero.eq(xs == 0),
                     m0.last.eq(last), m0.final.eq(last & (q == 3)), m0.q.eq(q),
                     rd.addr.eq(base + xs - 1)]
        next_base = Mux(base == (p.iv_rows - 1) * cols, 0, base + cols)
        with m.If(busy):
            m.d.sync += phase.eq(~phase)
            with m.If(last):
                # q0 -> q1 and q2 -> q3 read the same rows again; q1 -> q2 the bottom ones
                m.d.sync += q.eq(q + 1)
                with m.Switch(q):
                    with m.Case(0):
                        m.d.sync += [row.eq(req.quadrants[1].ra >> shift), base.eq(top_base)]
                    with m.Case(1):
                        m.d.sync += [row.eq(req.quadrants[2].ra >> shift), base.eq(bottom_base)]
                    with m.Case(2):
                        m.d.sync += [row.eq(req.quadrants[3].ra >> shift), base.eq(bottom_base)]
                    with m.Case(3):
                        m.d.sync += busy.eq(0)
            with m.Elif(phase):
                m.d.sync += [row.eq(row + 1), base.eq(next_base)]
        # stage 1: the read
        m1 = Signal(meta)
        m.d.sync += m1.eq(m0)
        # stage 2: the word read, registered as it comes out of the RAM (a block RAM
        # read is slow: no logic after it in the same cycle)
        value = Signal(entry)
        m2 = Signal(meta)
        m.d.sync += [m2.eq(m1), value.eq(Mux(m1.zero, 0, rd.data))]
        # stage 3: H[row, xb] kept, then the strip (H[row, xb] - H[row, xa]) mod 2^S
        high, strip = Signal(entry), Signal(entry)
        m3 = Signal(meta)
        m.d.sync += m3.eq(m2)
        with m.If(m2.valid & ~m2.phase):
            m.d.sync += high.eq(value)
        m.d.sync += [strip[k].eq(high[k] - value[k]) for k in range(k_fields)]
        # stage 3 out: a strip a cell row, into the summer's accumulators
        m.d.comb += [self.strip.valid.eq(m3.valid & m3.phase), self.strip.last.eq(m3.last),
                     self.strip.end.eq(m3.final), self.strip.data.eq(strip)]
        with m.If(m3.valid & m3.phase & m3.final):
            m.d.sync += pending.eq(0)
        return m
