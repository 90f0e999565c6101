"""Hamming distances to K binary receptive fields: DV_k = popcount(PB ^ D_k).

The dictionary is a register file of K T-bit fields written through `load`
at run time. Folding: params.fold XOR + popcount units (1..K) compute the K
distances of a patch in C = ceil(K / fold) cycles (params.cycles_per_pixel),
so a patch is taken every C cycles (the paper shares 20 units over K = 100:
C = 5). Latency 1 cycle unfolded (fold = K), C + 1 folded.
Legal: every CoreParams (T = W*W for 2 <= W <= 8, 1 <= K <= 1024, 1 <= fold <= K).
"""

from amaranth.hdl import Array, Cat, Const, Module, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .arith import popcount
from .binarize import PatchBinarizer
from .layouts import code_layout, dv_layout, field_load_layout, patch_in_layout

__all__ = ["HammingDistance", "PatchDistance", "dictionary_init"]


def dictionary_init(params, dictionary=None):
    """The K fields the distance stage holds after reset: the dictionary's
    (a model.Dictionary, checked against `params`: a mismatch raises), or
    zeros without one."""
    if dictionary is None:
        return [0] * params.num_fields
    return [int(f) for f in dictionary.check(params).fields]


class HammingDistance(wiring.Component):
    """Distances of each binary patch to the K fields of a loadable dictionary.

    Members
    -------
    i : In(stream.Signature(code_layout(params, tag)))
        Binary patches PB and their tags.
    o : Out(stream.Signature(dv_layout(params, tag)))
        DV and the tag.
    load : In(stream.Signature(field_load_layout(params)))
        Dictionary writes; always ready; an index >= K is ignored. With
        fold = K a write counts for patches accepted on later cycles; with
        fold < K keep writes away from `busy` (PatchDistance does). With
        `double_buffered`, writes go to a shadow bank instead.
    swap : In(1)
        With `double_buffered`: the shadow bank becomes the active one (all K
        fields at once); keep it away from `busy`.
    busy : Out(1)
        A patch is being compared with the fields (fold < K only).

    Parameters
    ----------
    config_domain : str
        The domain of the loaded fields (default "sync"): a domain on the same
        clock whose reset the datapath's does not include keeps them through
        that reset (the core's soft reset).
    """

    def __init__(self, params, *, dictionary=None, tag=unsigned(0), double_buffered=False,
                 config_domain="sync"):
        self._init = dictionary_init(params, dictionary)     # checks the dictionary first
        self.params, self._config = params, config_domain
        self.double_buffered = double_buffered
        self.cycles_per_patch = params.cycles_per_pixel
        self.latency = 1 if self.cycles_per_patch == 1 else self.cycles_per_patch + 1
        super().__init__({
            "i": In(stream.Signature(code_layout(params, tag))),
            "o": Out(stream.Signature(dv_layout(params, tag))),
            "load": In(stream.Signature(field_load_layout(params))),
            "swap": In(1),
            "busy": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        p, fold, groups = self.params, self.params.fold, self.cycles_per_patch
        fields = Array(Signal(p.patch_bits, init=init, name=f"field{k}")
                       for k, init in enumerate(self._init))
        written = fields
        if self.double_buffered:
            written = Array(Signal(p.patch_bits, init=init, name=f"shadow{k}",
                                   ) for k, init in enumerate(self._init))
            with m.If(self.swap):
                m.d[self._config] += [f.eq(w) for f, w in zip(fields, written)]
        m.d.comb += self.load.ready.eq(1)
        with m.If(self.load.valid & (self.load.payload.index < p.num_fields)):
            m.d[self._config] += written[self.load.payload.index].eq(self.load.payload.field)

        o_free = ~self.o.valid | self.o.ready
        if groups == 1:
            m.d.comb += self.i.ready.eq(o_free)
            with m.If(self.i.valid & self.i.ready):
                m.d.sync += [self.o.valid.eq(1), self.o.payload.tag.eq(self.i.payload.tag)]
                m.d.sync += [self.o.payload.dv[k].eq(popcount(self.i.payload.code ^ f))
                             for k, f in enumerate(fields)]
            with m.Elif(self.o.ready):
                m.d.sync += self.o.valid.eq(0)
            return m

        # folded: group g compares fields g*fold .. g*fold+fold-1, one group a cycle
        padded = list(fields) + [Const(0, p.patch_bits)] * (groups * fold - p.num_fields)
        group_fields = Array(Cat(*padded[g * fold:(g + 1) * fold]) for g in range(groups))
        busy, g = Signal(), Signal(range(groups))
        work = Signal.like(self.i.payload)
        dv = Signal(data.ArrayLayout(unsigned(p.dist_bits), groups * fold))
        current = group_fields[g]
        group_dv = [popcount(work.code ^ current[u * p.patch_bits:(u + 1) * p.patch_bits])
                    for u in range(fold)]
        last = busy & (g == groups - 1) & o_free

        m.d.comb += [self.busy.eq(busy), self.i.ready.eq(~busy | last)]
        with m.Switch(g):
            for group in range(groups):
                with m.Case(group):
                    m.d.sync += [dv[group * fold + u].eq(group_dv[u]) for u in range(fold)]
        with m.If(busy & (g != groups - 1)):
            m.d.sync += g.eq(g + 1)
        with m.If(last):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.tag.eq(work.tag), busy.eq(0),
                         g.eq(0)]
            for k in range(p.num_fields):
                group, unit = divmod(k, fold)
                m.d.sync += self.o.payload.dv[k].eq(
                    group_dv[unit] if group == groups - 1 else dv[k])
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [work.eq(self.i.payload), busy.eq(1), g.eq(0)]
        return m


class PatchDistance(wiring.Component):
    """Patch in, distance vector out: PatchBinarizer then HammingDistance.

    Loads and patches take effect in the order they are accepted: a patch
    accepted before a load uses the old field, one accepted after it the new
    one. While a load waits, no patch is accepted; the load is accepted once
    no earlier patch is still ahead of the dictionary.

    Members
    -------
    i : In(stream.Signature(patch_in_layout(params, tag)))
    o : Out(stream.Signature(dv_layout(params, tag)))
    load : In(stream.Signature(field_load_layout(params)))
        Dictionary writes, ordered with the patches as above; with
        `double_buffered` they go to the shadow bank, always ready.
    swap : In(1)
        With `double_buffered`: the shadow bank becomes active; keep it away
        from `busy`.
    busy : Out(1)
        A patch is inside the block.

    config_domain: as HammingDistance's.
    """

    def __init__(self, params, *, dictionary=None, tag=unsigned(0), double_buffered=False,
                 config_domain="sync"):
        dictionary_init(params, dictionary)     # a mismatch raises before a part is made
        self.params = params
        self._tag, self.double_buffered = tag, double_buffered
        self._distance = HammingDistance(params, dictionary=dictionary, tag=tag,
                                         double_buffered=double_buffered,
                                         config_domain=config_domain)
        self.cycles_per_patch = self._distance.cycles_per_patch
        self.latency = PatchBinarizer.latency + self._distance.latency
        super().__init__({
            "i": In(stream.Signature(patch_in_layout(params, tag))),
            "o": Out(stream.Signature(dv_layout(params, tag))),
            "load": In(stream.Signature(field_load_layout(params))),
            "swap": In(1),
            "busy": Out(1),
        })

    def expected_cycles(self, patches):
        """Cycles from the first patch offered to the last DV taken, with no idle
        input and an always-ready output: a patch every C cycles, plus the
        latency."""
        return (patches - 1) * self.cycles_per_patch + self.latency + 1

    def elaborate(self, platform):
        m = Module()
        m.submodules.binarize = binarize = PatchBinarizer(self.params, tag=self._tag)
        m.submodules.distance = distance = self._distance
        wiring.connect(m, binarize.o, distance.i)
        wiring.connect(m, distance.o, wiring.flipped(self.o))

        inside = binarize.busy | distance.busy
        ordered = 0 if self.double_buffered else self.load.valid    # writes wait for patches
        m.d.comb += [
            binarize.i.payload.eq(self.i.payload),
            binarize.i.valid.eq(self.i.valid & ~ordered),
            self.i.ready.eq(binarize.i.ready & ~ordered),
            distance.load.payload.eq(self.load.payload),
            distance.swap.eq(self.swap),
            self.busy.eq(inside | self.o.valid),
        ]
        if self.double_buffered:
            m.d.comb += [distance.load.valid.eq(self.load.valid), self.load.ready.eq(1)]
        else:
            m.d.comb += [distance.load.valid.eq(self.load.valid & ~inside),
                         self.load.ready.eq(~inside)]
        return m
