"""Region classification: requests over a stored frame, classified.

FramePooler (request check, quadrant sums) then Classifier (class matrix,
row arbiter, MACs). Every request gets one result, in request order: the
class likelihoods and label of its FV, the FV itself when `want_fv`, and its
error code; a request with an error is classified as FV = 0 (its
likelihoods are the biases) and must be read by its code.
"""

from amaranth.hdl import Module, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .classifier import Classifier, class_load_layout, class_out_layout
from .layouts import pixel_tag_layout
from .pooler import FramePooler
from .requests import request_layout
from .threshold import pfv_layout

__all__ = ["RegionClassifier", "region_request_layout", "region_result_layout"]


def _inner_tag(tag):
    return data.StructLayout({"want_fv": unsigned(1), "tag": tag})


def region_request_layout(params, tag=unsigned(0)):
    """Two inclusive corners, whether the FV should come back, and a tag."""
    return request_layout(params, _inner_tag(tag))


def region_result_layout(params, tag=unsigned(0)):
    return class_out_layout(params, data.StructLayout({"error": unsigned(2), "tag": tag}))


class RegionClassifier(wiring.Component):
    """Members
    -------
    pfv : In(stream.Signature(pfv_layout(params, pixel_tag_layout(params))))
        The frame's PFV stream (FeatureExtractor.o).
    i : In(stream.Signature(region_request_layout(params, tag)))
    o : Out(stream.Signature(region_result_layout(params, tag)))
    load : In(stream.Signature(class_load_layout(params)))
        Class matrix writes (Classifier).
    """

    def __init__(self, params, *, tag=unsigned(0), macs=None, model=None, init=None,
                 size=(0, 0)):
        self.params = params
        self._pooler = FramePooler(params, tag=_inner_tag(tag), init=init, size=size)
        self._classifier = Classifier(params, macs=macs, model=model,
                                      tag=data.StructLayout({"error": unsigned(2), "tag": tag}))
        self.cycles_per_fv = self._classifier.cycles_per_fv
        super().__init__({
            "pfv": In(stream.Signature(pfv_layout(params, pixel_tag_layout(params)))),
            "i": In(stream.Signature(region_request_layout(params, tag))),
            "o": Out(stream.Signature(region_result_layout(params, tag))),
            "load": In(stream.Signature(class_load_layout(params))),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.pool = pool = self._pooler
        m.submodules.classify = classify = self._classifier
        wiring.connect(m, wiring.flipped(self.pfv), pool.pfv)
        wiring.connect(m, wiring.flipped(self.i), pool.i)
        wiring.connect(m, wiring.flipped(self.load), classify.load)
        wiring.connect(m, classify.o, wiring.flipped(self.o))
        result = pool.o.payload
        m.d.comb += [
            classify.i.valid.eq(pool.o.valid), pool.o.ready.eq(classify.i.ready),
            classify.i.payload.fv.eq(result.fv),
            classify.i.payload.want_fv.eq(result.tag.want_fv),
            classify.i.payload.tag.error.eq(result.error),
            classify.i.payload.tag.tag.eq(result.tag.tag),
        ]
        return m
