"""Sigma threshold: the sparse PFV of a distance vector (docs/spec.md section 4).

    S = sum DV_k, Q = sum DV_k^2, V = K*Q - S^2
    R = isqrt(M^2 V) (M >= 0) or its ceiling (M < 0)      IntegerSqrt
    X = S*2^F - R (M >= 0) or S*2^F + R (M < 0)
    AT = #{d in 0..T : K*2^F*d < X}                       T+1 constant compares
    PFV_k = DV_k < AT                                     = DV_k < mu - m*sigma

Exact for every input. Legal: everything CoreParams allows. Stages: sums,
radicand, the square root (ceil(radicand_bits / 2) stages; none when m = 0),
the threshold and compare: latency 3 + that, one vector per cycle.
"""

from amaranth.hdl import Array, Cat, Const, Module, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import tree_sum
from .isqrt import IntegerSqrt
from .layouts import dv_layout, pfv_layout

__all__ = ["SigmaThreshold"]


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
        self.latency = 3 + self._sqrt_latency
        super().__init__({
            "i": In(stream.Signature(dv_layout(params, tag))),
            "o": Out(stream.Signature(pfv_layout(params, tag))),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        k, t, f, mf = p.num_fields, p.patch_bits, p.sparsity_frac_bits, p.sparsity_fixed
        carry = data.StructLayout({"dv": dv_layout(p).members["dv"],
                                   "total": unsigned(p.dist_sum_bits), "tag": self._tag})

        # stage 1: S and Q
        v1, c1 = Signal(), Signal(carry)
        squares = Signal(p.dist_sq_sum_bits)
        # stage 2: the radicand M^2 (K Q - S^2)
        v2, c2 = Signal(), Signal(carry)
        radicand = Signal(max(1, p.radicand_bits))

        if mf:
            m.submodules.sqrt = sqrt = IntegerSqrt(width=p.radicand_bits, tag=carry)
            mid_valid, mid_ready = sqrt.o.valid, sqrt.o.ready
            mid, root = sqrt.o.payload.tag, sqrt.o.payload.root + (
                (~sqrt.o.payload.exact) if mf < 0 else 0)
            m.d.comb += [sqrt.i.valid.eq(v2), sqrt.i.payload.x.eq(radicand),
                         sqrt.i.payload.tag.eq(c2)]
            adv2 = ~v2 | sqrt.i.ready
        else:
            mid_valid, mid, root = v2, c2, Const(0, 1)
            mid_ready = Signal()
            adv2 = ~v2 | mid_ready
        adv1 = ~v1 | adv2

        dv_in = self.i.payload.dv
        # DV_k^2 from a (T+1)-entry table: a few LUTs instead of a multiplier each
        square_of = Array(Const(d * d, (t * t).bit_length()) for d in range(t + 1))
        m.d.comb += self.i.ready.eq(adv1)
        with m.If(adv1):
            m.d.sync += [
                v1.eq(self.i.valid), c1.dv.eq(dv_in), c1.tag.eq(self.i.payload.tag),
                c1.total.eq(tree_sum([dv_in[j] for j in range(k)])),
                squares.eq(tree_sum([square_of[dv_in[j]] for j in range(k)])),
            ]
        with m.If(adv2):
            variance = k * squares - c1.total * c1.total
            m.d.sync += [v2.eq(v1), c2.eq(c1), radicand.eq(mf * mf * variance)]

        # last stage: the level AT and the compares
        o_free = ~self.o.valid | self.o.ready
        m.d.comb += mid_ready.eq(o_free)
        x = Signal(signed(p.threshold_bits + 1))
        scaled = mid.total << f
        m.d.comb += x.eq(scaled - root if mf >= 0 else scaled + root)
        step = k << f
        level = tree_sum([x > step * d for d in range(t + 1)])
        with m.If(mid_valid & o_free):
            m.d.sync += [
                self.o.valid.eq(1), self.o.payload.tag.eq(mid.tag),
                self.o.payload.pfv.eq(Cat(mid.dv[j] < level for j in range(k))),
            ]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m
