"""Patch binarization: PB_t = (T * P_t >= sum(P)), bit t = i*W + j.

A pixel is 1 when it is not below the patch mean; the compare is exact and
needs no divider (docs/spec.md section 2). Legal: 2 <= W <= 8, 1..16-bit pixels.
Two registered stages (sum, compare): latency 2 cycles, one patch per cycle.
"""

from amaranth.hdl import Cat, Module, Signal, unsigned
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import tree_sum
from .layouts import code_layout, patch_in_layout

__all__ = ["PatchBinarizer"]


class PatchBinarizer(wiring.Component):
    """Binarizes each W x W patch against its own mean.

    Members
    -------
    i : In(stream.Signature(patch_in_layout(params, tag)))
        Patches (pixel t = i*W + j) and what travels with them.
    o : Out(stream.Signature(code_layout(params, tag)))
        The binary patch PB, bit t for pixel t, and the tag.
    busy : Out(1)
        A patch is inside the block (in either stage).
    """

    latency = 2

    def __init__(self, params, *, tag=unsigned(0)):
        self.params = params
        super().__init__({
            "i": In(stream.Signature(patch_in_layout(params, tag))),
            "o": Out(stream.Signature(code_layout(params, tag))),
            "busy": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        held = Signal()                       # stage 1 holds a patch, its sum and tag
        patch = Signal.like(self.i.payload)
        total = Signal(p.patch_sum_bits)
        advance = ~self.o.valid | self.o.ready

        m.d.comb += [
            self.i.ready.eq(~held | advance),
            self.busy.eq(held | self.o.valid),
        ]
        pixels = self.i.payload.patch
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [held.eq(1), patch.eq(self.i.payload),
                         total.eq(tree_sum([pixels[t] for t in range(p.patch_bits)]))]
        with m.Elif(advance):
            m.d.sync += held.eq(0)

        with m.If(held & advance):
            m.d.sync += [
                self.o.valid.eq(1),
                self.o.payload.code.eq(Cat(patch.patch[t] * p.patch_bits >= total
                                           for t in range(p.patch_bits))),
                self.o.payload.tag.eq(patch.tag),
            ]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m
