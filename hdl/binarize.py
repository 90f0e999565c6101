"""Patch binarization: PB_t = (T * P_t >= sum(P)), bit t = i*W + j.

A pixel is 1 when it is not below the patch mean; the compare is exact and
needs no divider (docs/spec.md section 2). Legal: 2 <= W <= 8, 1..16-bit pixels.

Three registered stages, one patch per cycle, latency 3:

    stage 1   the sums of groups of `group_size` neighbouring pixels (the
              first half of the balanced adder tree: 4 groups of 4 for W = 4)
    stage 2   the patch sum S, the sum of the groups (the second half)
    stage 3   the T compares T * P_t >= S: the output register

A stall stops the stages only as far back as they hold patches (a bubble is
filled): stage k takes a patch when it is empty or stage k + 1 takes its own.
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
        A patch is inside the block (in any stage).
    """

    latency = 3

    def __init__(self, params, *, tag=unsigned(0)):
        self.params = params
        levels = (params.patch_bits - 1).bit_length()        # of the whole adder tree
        self.group_size = 1 << -(-levels // 2)                # pixels summed in stage 1
        super().__init__({
            "i": In(stream.Signature(patch_in_layout(params, tag))),
            "o": Out(stream.Signature(code_layout(params, tag))),
            "busy": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        p, size = self.params, self.group_size
        pixels = self.i.payload.patch
        groups = [[pixels[t] for t in range(g, min(g + size, p.patch_bits))]
                  for g in range(0, p.patch_bits, size)]

        held1, held2 = Signal(), Signal()     # stages 1 and 2 hold a patch
        patch1, patch2 = Signal.like(self.i.payload), Signal.like(self.i.payload)
        parts = [Signal(range(len(group) * p.pixel_max + 1), name=f"part{n}")
                 for n, group in enumerate(groups)]
        total = Signal(p.patch_sum_bits)
        advance3 = ~self.o.valid | self.o.ready
        advance2 = ~held2 | advance3
        m.d.comb += [self.i.ready.eq(~held1 | advance2),
                     self.busy.eq(held1 | held2 | self.o.valid)]

        with m.If(self.i.ready):
            m.d.sync += [held1.eq(self.i.valid), patch1.eq(self.i.payload)]
            m.d.sync += [part.eq(tree_sum(group)) for part, group in zip(parts, groups)]
        with m.If(advance2):
            m.d.sync += [held2.eq(held1), patch2.eq(patch1), total.eq(tree_sum(parts))]
        with m.If(advance3):
            m.d.sync += [
                self.o.valid.eq(held2),
                self.o.payload.code.eq(Cat(patch2.patch[t] * p.patch_bits >= total
                                           for t in range(p.patch_bits))),
                self.o.payload.tag.eq(patch2.tag),
            ]
        return m
