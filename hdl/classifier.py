"""Linear classification of feature vectors (docs/spec.md section 6).

    CL_j = b_j + sum_g C_jg * FV_g         j < R, exact in likelihood_bits
    CL_j = 0                               R <= j < J (rows not in use)
    label = the smallest j < R with CL_j = max CL

The class matrix C (J rows of G = 4K signed coef_bits coefficients) and the
J signed bias_bits biases live in two block RAMs written through `load` at
run time; R, the number of rows in use (1..J), is a register (the model's
row count at build time, J without a model), so that a J' < J row model,
such as the two-row form of a binary problem, is neither padded nor slowed.

Folding (the paper's Fig. 5: a row arbiter and `macs` multipliers, 20 for
J = 10, G = 400): the row arbiter walks the rows j = 0..R-1 and, within a
row, the G elements in N = ceil(G / macs) groups of `macs` elements, one
group a cycle. Coefficient word j*N + n of the coefficient RAM holds
C[j, n*macs .. n*macs + macs - 1] (zero past G), so one synchronous read
gives every MAC its coefficient. Stages: read (coefficients, bias, the FV
group), multiply, accumulate, and the row's compare. A FV is taken, walked,
and its result written to the output register; the next FV is taken when
the output is free (or being taken):

    cycles_per_fv = R * N + 4      (the FV's transfer cycle to its result's)
    expected_cycles(n) = n * cycles_per_fv + 1   (FVs back to back, o ready)

The RAM is written a whole word at a time (no lane enables, so it packs
into few blocks): a coefficient load reads its word and writes it back with
the one lane changed, one load every two cycles. Loads are ordered with the FVs: a
load waits while the arbiter reads, a FV waits for the loads before it.

`macs` and N are params.macs and params.mac_groups. The RAMs' contents
after configuration are `class_matrix_init(params, model)`, the one layout of
the coefficient words (the FPGA flow's memory images are made from it).

Legal: every CoreParams. Products are exact (coef_bits + fv_bits bits), the
sums wrap in likelihood_bits, which holds every CL_j, so the result is exact.
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, memory, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import tree_sum
from .layouts import (ClassLoadKind, class_in_layout, class_load_layout, class_out_layout,
                      coef_word_layout)

__all__ = ["Classifier", "class_matrix_init"]

PIPELINE = 4            # cycles of a FV beyond its R * N reads


def class_matrix_init(params, model=None):
    """(coefficient words, biases): the contents of the class-matrix RAMs
    with `model` loaded (a QuantizedClassifier, or None: zeros).

    Word j*N + n (N = params.mac_groups) is [C[j, n*macs + u] for u <
    macs], zero past G; bias j is b_j; the rows past the model's are zero.
    A model that does not fit `params` raises.
    """
    macs, n = params.macs, params.mac_groups
    coefs = [[0] * macs for _ in range(params.num_classes * n)]
    bias = [0] * params.num_classes
    if model is None:
        return coefs, bias
    # duck-typed: the HDL does not import the golden model (brfcore.model's
    # QuantizedClassifier is the one such object)
    if not all(hasattr(model, name) for name in ("coefs", "bias", "check")):
        raise TypeError(f"model must be a QuantizedClassifier or None, not {model!r}")
    model.check(params)
    for j, (row, b) in enumerate(zip(model.coefs, model.bias)):
        bias[j] = int(b)
        for g, c in enumerate(row):
            coefs[j * n + g // macs][g % macs] = int(c)
    return coefs, bias


class Classifier(wiring.Component):
    """Class likelihoods and label of each feature vector, from a class matrix
    loaded at run time.

    Parameters
    ----------
    params : CoreParams
        Its `macs` is the number of multiply-accumulate units.
    tag : shape
        What travels with each FV to its result.
    model : QuantizedClassifier or None
        The initial contents (the RAMs' configuration image): its rows,
        biases and row count R. None: J rows of zeros, R = J. Rows past the
        model's hold zeros. A reset restores R, not the RAMs.
    config_domain : str
        The domain of R (default "sync"): one whose reset the datapath's does
        not include keeps R through that reset (the core's soft reset).

    Members
    -------
    i : In(stream.Signature(class_in_layout(params, tag)))
        Feature vectors. Not ready while a load is offered or written.
    o : Out(stream.Signature(class_out_layout(params, tag)))
        One result per FV, in order (the FV is returned whole, always: a
        consumer that forwards FVs on request reads `want_fv`).
    load : In(stream.Signature(class_load_layout(params)))
        Class matrix writes: COEF C[row, index], BIAS b[row], ROWS R = value.
        A row >= J, an index >= G, or for ROWS a value outside 1..J, is
        ignored. One load every two cycles; a load waits while a FV is read from
        the memories (its R * N read cycles), and a FV waits while a load is
        offered and for the two cycles that write the last one, so each FV
        uses exactly the loads accepted before it.

    Attributes
    ----------
    rows (R after reset), cycles_per_fv = latency = R * N + 4 (from a FV's
    transfer to its result's first valid cycle; with the output ready, the
    next FV is taken then), cycles_for(rows), expected_cycles(n).
    """

    def __init__(self, params, *, tag=unsigned(0), model=None, config_domain="sync"):
        self._contents = class_matrix_init(params, model)      # checks the model first
        self.params, self._config, self._tag = params, config_domain, tag
        self.rows = params.num_classes if model is None else len(model.bias)
        super().__init__({
            "i": In(stream.Signature(class_in_layout(params, tag))),
            "o": Out(stream.Signature(class_out_layout(params, tag))),
            "load": In(stream.Signature(class_load_layout(params))),
        })

    def cycles_for(self, rows):
        """Cycles per FV with R = rows in use."""
        return rows * self.params.mac_groups + PIPELINE

    @property
    def cycles_per_fv(self):
        return self.cycles_for(self.rows)

    @property
    def latency(self):
        """From the cycle a FV is taken to the first cycle its result is offered."""
        return self.cycles_per_fv

    def expected_cycles(self, fvs, *, rows=None):
        """Cycles from the first FV offered to the last result taken, with FVs
        offered back to back and the output always ready: one FV per
        cycles_per_fv."""
        return fvs * self.cycles_for(self.rows if rows is None else rows) + 1

    def elaborate(self, platform):
        m = Module()
        p, macs, n_groups = self.params, self.params.macs, self.params.mac_groups
        rows_max, lk_bits = p.num_classes, p.likelihood_bits
        init_coefs, init_bias = self._contents
        # whole-word writes (no lane enables): the RAM stays macs * coef_bits wide
        # and packs into few blocks; a coefficient load is a read-modify-write
        m.submodules.coefs = coefs = memory.Memory(
            shape=coef_word_layout(p), depth=rows_max * n_groups, init=init_coefs)
        m.submodules.biases = biases = memory.Memory(
            shape=signed(p.bias_bits), depth=rows_max, init=init_bias)
        coef_wr, bias_wr = coefs.write_port(), biases.write_port()
        coef_rd = coefs.read_port()
        bias_rd = biases.read_port()

        rows = Signal(range(rows_max + 1), init=self.rows)
        walking = Signal()        # the row arbiter reads the memories
        busy = Signal()           # a FV is taken and its result not yet out
        o_free = ~self.o.valid | self.o.ready
        addr = Signal(range(rows_max * n_groups))      # the arbiter's word j*N + n
        group_n = Signal(range(n_groups))
        row_j = Signal(p.label_bits)

        # -- loads: taken while the arbiter is idle, every other cycle; stage 1
        # writes a bias or R and reads a coefficient's word, stage 2 writes the
        # word back with its lane (before the next load's stage 1 reads)
        load1, load1_valid = Signal(class_load_layout(p)), Signal()
        m.d.comb += self.load.ready.eq(~walking & ~load1_valid)
        m.d.sync += load1_valid.eq(self.load.valid & self.load.ready)
        with m.If(self.load.valid & self.load.ready):
            m.d.sync += load1.eq(self.load.payload)
        in_row = load1.row < rows_max
        is_coef = (load1.kind == ClassLoadKind.COEF) & in_row & \
            (load1.index < p.feature_len)
        load2_valid, load2_coef = Signal(), Signal()
        load2_addr, load2_lane = Signal.like(coef_wr.addr), Signal(range(macs))
        load2_value = Signal(signed(p.coef_bits))
        m.d.sync += [load2_valid.eq(load1_valid), load2_coef.eq(load1_valid & is_coef),
                     load2_addr.eq(load1.row * n_groups + load1.index // macs),
                     load2_lane.eq(load1.index % macs), load2_value.eq(load1.value)]
        m.d.comb += [
            coef_rd.addr.eq(Mux(walking, addr, load1.row * n_groups + load1.index // macs)),
            coef_rd.en.eq(walking | (load1_valid & is_coef)),
            coef_wr.addr.eq(load2_addr), coef_wr.en.eq(load2_coef),
            coef_wr.data.eq(Cat(Mux(load2_lane == u, load2_value, coef_rd.data[u])
                                for u in range(macs))),
            bias_wr.addr.eq(load1.row), bias_wr.data.eq(load1.value),
            bias_wr.en.eq(load1_valid & (load1.kind == ClassLoadKind.BIAS) & in_row),
        ]
        with m.If(load1_valid & (load1.kind == ClassLoadKind.ROWS) &
                  (load1.value >= 1) & (load1.value <= rows_max)):
            m.d[self._config] += rows.eq(load1.value)

        # -- accept a FV once the loads before it are written; it stays in `work`
        # until its result is taken ---------------------------------------------
        work = Signal(class_in_layout(p, self._tag))
        m.d.comb += [
            self.i.ready.eq(~busy & o_free & ~self.load.valid & ~load1_valid & ~load2_valid),
            self.o.payload.fv.eq(work.fv), self.o.payload.want_fv.eq(work.want_fv),
            self.o.payload.tag.eq(work.tag),
        ]
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [work.eq(self.i.payload), busy.eq(1), walking.eq(1), addr.eq(0),
                         group_n.eq(0), row_j.eq(0)]
            m.d.sync += [self.o.payload.likelihoods[j].eq(0) for j in range(rows_max)]

        # -- read stage: the row arbiter, one coefficient word a cycle -------------
        meta = data.StructLayout({"first": 1, "last": 1, "final": 1,
                                  "row": unsigned(p.label_bits)})
        v1, m1 = Signal(), Signal(meta)
        end_of_row = group_n == n_groups - 1
        final = end_of_row & (row_j == rows - 1)
        fv_word = Cat(work.fv.as_value(),
                      Const(0, (n_groups * macs - p.feature_len) * p.fv_bits))
        width = macs * p.fv_bits
        fv_group = Signal(data.ArrayLayout(unsigned(p.fv_bits), macs))
        m.d.comb += [bias_rd.addr.eq(row_j), bias_rd.en.eq(walking & (group_n == 0))]
        m.d.sync += [v1.eq(walking), m1.first.eq(group_n == 0), m1.last.eq(end_of_row),
                     m1.final.eq(final), m1.row.eq(row_j),
                     fv_group.eq(fv_word.word_select(group_n, width) if n_groups > 1
                                 else fv_word)]
        with m.If(walking):
            m.d.sync += addr.eq(addr + 1)
            with m.If(end_of_row):
                m.d.sync += [group_n.eq(0), row_j.eq(row_j + 1)]
            with m.Else():
                m.d.sync += group_n.eq(group_n + 1)
            with m.If(final):
                m.d.sync += walking.eq(0)

        # -- multiply stage: macs products ------------------------------------------
        v2, m2 = Signal(), Signal(meta)
        products = Signal(data.ArrayLayout(signed(p.coef_bits + p.fv_bits), macs))
        bias = Signal(signed(p.bias_bits))
        m.d.sync += [v2.eq(v1), m2.eq(m1), bias.eq(bias_rd.data)]
        m.d.sync += [products[u].eq(coef_rd.data[u] * fv_group[u]) for u in range(macs)]

        # -- accumulate stage: CL_j = b_j + the groups' sums, wrapping in lk_bits --
        v3, m3 = Signal(), Signal(meta)
        acc = Signal(signed(lk_bits))
        m.d.sync += [v3.eq(v2), m3.eq(m2)]
        with m.If(v2):
            m.d.sync += acc.eq(Mux(m2.first, bias, acc) + tree_sum(
                [products[u] for u in range(macs)]))

        # -- compare stage: the row's likelihood, the first largest, the result ---
        best = Signal(signed(lk_bits))
        with m.If(v3 & m3.last):
            m.d.sync += self.o.payload.likelihoods[m3.row].eq(acc)
            with m.If((m3.row == 0) | (acc > best)):
                m.d.sync += [best.eq(acc), self.o.payload.label.eq(m3.row)]
        with m.If(v3 & m3.final):
            m.d.sync += [self.o.valid.eq(1), busy.eq(0)]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m
