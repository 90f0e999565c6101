"""Hamming distances to K binary receptive fields: DV_k = popcount(PB ^ D_k).

The dictionary is a register file of K T-bit fields written through `load`
at run time (paper: "the entries can be updated any time"). Legal: T = W*W
for 2 <= W <= 8, 1 <= K <= 1024. One registered stage: latency 1 cycle, one
patch per cycle, all K distances in parallel.
"""

from amaranth.hdl import Array, Module, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import popcount
from .binarize import PatchBinarizer, patch_layout

__all__ = ["HammingDistance", "PatchDistance", "distance_layout", "field_load_layout"]


def distance_layout(params):
    """DV: K distances of dist_bits each, element k for field k."""
    return data.ArrayLayout(unsigned(params.dist_bits), params.num_fields)


def field_load_layout(params):
    """One dictionary write: field `index` (0..K-1) becomes `field`."""
    return data.StructLayout({
        "index": unsigned(params.field_index_bits),
        "field": unsigned(params.patch_bits),
    })


def _initial_fields(component, params, dictionary):
    """The reset value of the K fields; a dictionary that does not fit raises
    (and the half-made component is not reported as unused)."""
    if dictionary is None:
        return [0] * params.num_fields
    try:
        dictionary.check(params)
    except Exception:
        component._MustUse__silence = True
        raise
    return [int(f) for f in dictionary.fields]


class HammingDistance(wiring.Component):
    """Distances of each binary patch to the K fields of a loadable dictionary.

    Members
    -------
    i : In(stream.Signature(unsigned(T)))
        Binary patches PB.
    o : Out(stream.Signature(distance_layout(params)))
        DV, computed with the dictionary as it is on the cycle PB is accepted.
    load : In(stream.Signature(field_load_layout(params)))
        Dictionary writes; always ready; an index >= K is ignored. A write
        takes effect for patches accepted on later cycles.
    """

    latency = 1

    def __init__(self, params, *, dictionary=None):
        self.params = params
        self._init = _initial_fields(self, params, dictionary)
        super().__init__({
            "i": In(stream.Signature(unsigned(params.patch_bits))),
            "o": Out(stream.Signature(distance_layout(params))),
            "load": In(stream.Signature(field_load_layout(params))),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        fields = Array(Signal(p.patch_bits, init=init, name=f"field{k}")
                       for k, init in enumerate(self._init))

        m.d.comb += self.load.ready.eq(1)
        with m.If(self.load.valid & (self.load.payload.index < p.num_fields)):
            m.d.sync += fields[self.load.payload.index].eq(self.load.payload.field)

        m.d.comb += self.i.ready.eq(~self.o.valid | self.o.ready)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += self.o.valid.eq(1)
            m.d.sync += [self.o.payload[k].eq(popcount(self.i.payload ^ f))
                         for k, f in enumerate(fields)]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m


class PatchDistance(wiring.Component):
    """Patch in, distance vector out: PatchBinarizer then HammingDistance.

    Loads and patches take effect in the order they are accepted: a patch
    accepted before a load uses the old field, one accepted after it the new
    one. While a load waits, no patch is accepted; the load is accepted once
    no earlier patch is still ahead of the dictionary.

    Members
    -------
    i : In(stream.Signature(patch_layout(params)))
    o : Out(stream.Signature(distance_layout(params)))
    load : In(stream.Signature(field_load_layout(params)))
    """

    latency = PatchBinarizer.latency + HammingDistance.latency

    @classmethod
    def expected_cycles(cls, patches):
        """Cycles from the first patch offered to the last DV taken, with no idle
        input and an always-ready output: one patch per cycle plus the latency."""
        return patches + cls.latency

    def __init__(self, params, *, dictionary=None):
        self.params = params
        self._dictionary = dictionary
        _initial_fields(self, params, dictionary)
        super().__init__({
            "i": In(stream.Signature(patch_layout(params))),
            "o": Out(stream.Signature(distance_layout(params))),
            "load": In(stream.Signature(field_load_layout(params))),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.binarize = binarize = PatchBinarizer(self.params)
        m.submodules.distance = distance = HammingDistance(self.params,
                                                           dictionary=self._dictionary)
        wiring.connect(m, binarize.o, distance.i)
        wiring.connect(m, distance.o, wiring.flipped(self.o))

        m.d.comb += [
            binarize.i.payload.eq(self.i.payload),
            binarize.i.valid.eq(self.i.valid & ~self.load.valid),
            self.i.ready.eq(binarize.i.ready & ~self.load.valid),
            distance.load.payload.eq(self.load.payload),
            distance.load.valid.eq(self.load.valid & ~binarize.busy),
            self.load.ready.eq(~binarize.busy),
        ]
        return m
