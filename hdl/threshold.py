"""Sigma threshold: the sparse PFV of a distance vector (docs/spec.md section 4).

    S = sum DV_k, Q = sum DV_k^2, V = K*Q - S^2
    R = isqrt(M^2 V) (M >= 0) or its ceiling (M < 0)      IntegerSqrt
    X = S*2^F - R (M >= 0) or S*2^F + R (M < 0)
    AT = #{d in 0..T : K*2^F*d < X}                       T+1 constant compares
    PFV_k = DV_k < AT                                     = DV_k < mu - m*sigma

Exact for every input. Legal: everything CoreParams allows. One vector per
cycle through registered stages, each a short path (the sums a tree of at
most GROUP inputs per stage):

    1, 2  partial sums of S and Q over groups of GROUP, then of GROUP partials
    3     S and Q
    4-6   S^2 and K*Q, then V = K*Q - S^2, then the radicand M^2 V (only when
          M != 0)
    sqrt  ceil(radicand_bits / 2) stages of IntegerSqrt (only when M != 0)
    7     X
    8     the T+1 constant compares K*2^F*d < X (a thermometer code)
    9     AT, their count
    10    the K compares, the output register

Latency 7, or 10 + the square root's stages when M != 0 (`latency`).
"""

from amaranth.hdl import Array, Cat, Const, Module, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import popcount, tree_sum
from .isqrt import IntegerSqrt
from .layouts import dv_layout, pfv_layout

__all__ = ["SigmaThreshold", "GROUP"]

GROUP = 5           # inputs of each adder tree between two registers


def _groups(values, size=GROUP):
    return [values[n:n + size] for n in range(0, len(values), size)]


class SigmaThreshold(wiring.Component):
    """Distance vector in, pixel feature vector out.

    Members
    -------
    i : In(stream.Signature(dv_layout(params, tag)))
    o : Out(stream.Signature(pfv_layout(params, tag)))
    """

    def __init__(self, params, *, tag=unsigned(0)):
        self.params = params
        self._tag = tag
        m = params.sparsity_fixed
        self._sqrt_latency = IntegerSqrt.latency_for(params.radicand_bits) if m else 0
        self.latency = 10 + self._sqrt_latency if m else 7
        super().__init__({
            "i": In(stream.Signature(dv_layout(params, tag))),
            "o": Out(stream.Signature(pfv_layout(params, tag))),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        k, t, f, mf = p.num_fields, p.patch_bits, p.sparsity_frac_bits, p.sparsity_fixed
        dv_shape = dv_layout(p).members["dv"]
        carry = data.StructLayout({"dv": dv_shape, "tag": self._tag})
        summed = data.StructLayout({"dv": dv_shape, "total": unsigned(p.dist_sum_bits),
                                    "tag": self._tag})

        # every stage register loads when it is empty or its item moves on: one
        # stall signal runs back from the output, as in a shift register
        o_free = ~self.o.valid | self.o.ready

        def stage(payload_shape, name):
            return Signal(name=f"{name}_valid"), Signal(payload_shape, name=name)

        def advance(valid, downstream):
            return ~valid | downstream

        # stages 1 and 2: partial sums over groups, then over groups of partials
        n1 = -(-k // GROUP)
        n2 = -(-n1 // GROUP)
        v1, c1 = stage(carry, "s1")
        s1 = [Signal(range(len(g) * t + 1), name=f"s1_sum{n}")
              for n, g in enumerate(_groups(list(range(k))))]
        q1 = [Signal(range(len(g) * t * t + 1), name=f"s1_sq{n}")
              for n, g in enumerate(_groups(list(range(k))))]
        v2, c2 = stage(carry, "s2")
        s2 = [Signal(range(GROUP * GROUP * t + 1), name=f"s2_sum{n}") for n in range(n2)]
        q2 = [Signal(range(GROUP * GROUP * t * t + 1), name=f"s2_sq{n}") for n in range(n2)]
        v3, c3 = stage(summed, "s3")
        squares = Signal(p.dist_sq_sum_bits)

        if mf:
            v4a, c4a = stage(summed, "s4a")
            total_sq = Signal(2 * p.dist_sum_bits)
            k_squares = Signal(p.dist_sq_sum_bits + k.bit_length())
            v4, c4 = stage(summed, "s4")
            variance = Signal(p.variance_bits)
            v5, c5 = stage(summed, "s5")
            radicand = Signal(max(1, p.radicand_bits))
            m.submodules.sqrt = sqrt = IntegerSqrt(width=p.radicand_bits, tag=summed)
            mid_valid, mid = sqrt.o.valid, sqrt.o.payload.tag
            root = sqrt.o.payload.root + ((~sqrt.o.payload.exact) if mf < 0 else 0)
            m.d.comb += [sqrt.i.valid.eq(v5), sqrt.i.payload.x.eq(radicand),
                         sqrt.i.payload.tag.eq(c5)]
            adv5 = advance(v5, sqrt.i.ready)
        else:
            mid_valid, mid, root = v3, c3, Const(0, 1)

        v6, c6 = stage(carry, "s6")
        x = Signal(signed(p.threshold_bits + 1))
        v7, c7 = stage(carry, "s7")
        above = Signal(t + 1)
        v8, c8 = stage(carry, "s8")
        level = Signal(p.level_bits)

        adv8 = advance(v8, o_free)
        adv7 = advance(v7, adv8)
        adv6 = advance(v6, adv7)
        mid_ready = adv6
        if mf:
            m.d.comb += sqrt.o.ready.eq(mid_ready)
            adv4 = advance(v4, adv5)
            adv4a = advance(v4a, adv4)
            adv3 = advance(v3, adv4a)
        else:
            adv3 = advance(v3, mid_ready)
        adv2 = advance(v2, adv3)
        adv1 = advance(v1, adv2)

        dv_in = self.i.payload.dv
        # DV_k^2 from a (T+1)-entry table: a few LUTs instead of a multiplier each
        square_of = Array(Const(d * d, (t * t).bit_length()) for d in range(t + 1))
        m.d.comb += self.i.ready.eq(adv1)
        with m.If(adv1):
            m.d.sync += [v1.eq(self.i.valid), c1.dv.eq(dv_in), c1.tag.eq(self.i.payload.tag)]
            for n, group in enumerate(_groups(list(range(k)))):
                m.d.sync += [s1[n].eq(tree_sum([dv_in[j] for j in group])),
                             q1[n].eq(tree_sum([square_of[dv_in[j]] for j in group]))]
        with m.If(adv2):
            m.d.sync += [v2.eq(v1), c2.eq(c1)]
            for n in range(n2):
                m.d.sync += [s2[n].eq(tree_sum(s1[n * GROUP:(n + 1) * GROUP])),
                             q2[n].eq(tree_sum(q1[n * GROUP:(n + 1) * GROUP]))]
        with m.If(adv3):
            m.d.sync += [v3.eq(v2), c3.dv.eq(c2.dv), c3.tag.eq(c2.tag),
                         c3.total.eq(tree_sum(s2)), squares.eq(tree_sum(q2))]
        if mf:
            with m.If(adv4a):
                m.d.sync += [v4a.eq(v3), c4a.eq(c3), total_sq.eq(c3.total * c3.total),
                             k_squares.eq(k * squares)]
            with m.If(adv4):
                m.d.sync += [v4.eq(v4a), c4.eq(c4a), variance.eq(k_squares - total_sq)]
            with m.If(adv5):
                m.d.sync += [v5.eq(v4), c5.eq(c4), radicand.eq(mf * mf * variance)]

        # stage 6: X; 7: its constant compares; 8: the level AT; then the compares
        scaled = mid.total << f
        with m.If(adv6):
            m.d.sync += [v6.eq(mid_valid), c6.dv.eq(mid.dv), c6.tag.eq(mid.tag),
                         x.eq(scaled - root if mf >= 0 else scaled + root)]
        step = k << f
        with m.If(adv7):
            m.d.sync += [v7.eq(v6), c7.eq(c6), above.eq(Cat(x > step * d for d in range(t + 1)))]
        with m.If(adv8):
            m.d.sync += [v8.eq(v7), c8.eq(c7), level.eq(popcount(above))]
        with m.If(v8 & o_free):
            m.d.sync += [
                self.o.valid.eq(1), self.o.payload.tag.eq(c8.tag),
                self.o.payload.pfv.eq(Cat(c8.dv[j] < level for j in range(k))),
            ]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m
