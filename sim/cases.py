"""Test cases: stimulus for a block, the golden model's expected outputs, and
the comparison that reports mismatches with their frame coordinates."""

from dataclasses import dataclass, field


import numpy as np

from ..hdl.layouts import (field_load_layout, group_tag_layout, pack, patch_item_layout,
                           pfv_layout, pixel_tag_layout, region_request_layout,
                           region_result_layout, request_layout, result_layout, unpack,
                           video_layout)
from ..hdl.summation import summer_cycles
from ..model.binarize import binarize_patches, frame_patches
from ..model.dictionary import Dictionary
from ..model.extract import distances, extract_pfv, pfv_of_codes
from ..model.pool import check_requests, pool_features
from ..model.store import group_results
from ..model.video import take_patch_items
from . import SIMULATORS
from .bits import pack_rows, unpack_rows
from .cocotb_run import simulate_verilog
from .engine import BenchConfig
from .pysim import simulate_amaranth

__all__ = ["Case", "Mismatch", "distance_case", "reload_writes", "take_patch_case",
           "extractor_case", "pool_case", "region_case", "band_case", "region_band_case", "pfv_items", "run_case",
           "compare"]


@dataclass
class Mismatch:
    port: str
    index: int
    coord: tuple
    expected: list
    got: list


@dataclass
class Case:
    """A BenchConfig with the words every output must carry."""
    config: BenchConfig
    expected: dict                               # {port: [int]}
    decode: dict = field(default_factory=dict)   # {port: word -> readable value}
    coords: dict = field(default_factory=dict)   # {port: [(row, col)] per output}
    probes: dict = field(default_factory=dict)   # {"port.member": value at the end}


def compare(case, result, *, limit=10):
    """(number of mismatching outputs, the first `limit` as Mismatch)."""
    count, shown = 0, []
    for port, expected in case.expected.items():
        got = result.outputs[port]
        n = min(len(got), len(expected))
        bad = [i for i in range(n) if got[i] != expected[i]]
        bad += list(range(n, max(len(got), len(expected))))        # missing or extra
        bad += [len(expected)] * result.extra.get(port, 0)
        count += len(bad)
        decode = case.decode.get(port, lambda w: w)
        coords = case.coords.get(port, [])
        for i in bad[:max(0, limit - len(shown))]:
            shown.append(Mismatch(port, i, coords[i] if i < len(coords) else None,
                                  decode(expected[i]) if i < len(expected) else None,
                                  decode(got[i]) if i < len(got) else None))
    for name, want in case.probes.items():
        if result.probes.get(name) != want:
            count += 1
            if len(shown) < limit:
                shown.append(Mismatch(name, 0, None, want, result.probes.get(name)))
    return count, shown


def run_case(case, component, simulator, **kwargs):
    """Run a case on one of SIMULATORS; returns the BenchResult."""
    if simulator not in SIMULATORS:
        raise ValueError(f"simulator {simulator!r} is not supported: allowed "
                         f"{', '.join(SIMULATORS)}")
    if simulator == "amaranth":
        return simulate_amaranth(component, case.config, **kwargs)
    return simulate_verilog(component, case.config, simulator, **kwargs)


def distance_case(params, dictionary, frame, *, writes=(), idle=0.0, backpressure=0.0,
                  seed=0):
    """Every patch of `frame` through the binarize + distance stage (a patch
    every params.cycles_per_pixel cycles at most).

    `writes` = [(n, index, field)]: dictionary writes offered just before the
    n-th patch (n = number of patches: after the last); the patches from n on
    must see them. An index >= K must be ignored.
    """
    patches = frame_patches(frame, params)
    codes = binarize_patches(patches, params)
    words = pack_rows(patches, params.pixel_bits)
    layout = field_load_layout(params)
    fields = dictionary.check(params).fields.copy()
    expected = np.empty((len(patches), params.num_fields), np.uint64)
    inputs, done = [], 0
    for n, index, value in sorted(writes, key=lambda w: w[0]) + [(len(patches), None, None)]:
        expected[done:n] = distances(codes[done:n], Dictionary(params.patch_size, fields))
        inputs += [("i", w) for w in words[done:n]]
        done = n
        if index is not None:
            inputs.append(("load", pack(layout, {"index": index, "field": value})))
            if index < params.num_fields:
                fields[index] = value
    w_out = frame.shape[1] - params.patch_size + 1
    a = params.patch_anchor
    coords = [(n // w_out + a, n % w_out + a) for n in range(len(patches))]
    config = BenchConfig(inputs=inputs, outputs={"o": len(patches)}, idle=idle,
                         backpressure=backpressure, seed=seed,
                         max_cycles=20 * (len(inputs) * params.cycles_per_pixel + 100))
    k, bits = params.num_fields, params.dist_bits
    return Case(config, {"o": pack_rows(expected, bits)},
                {"o": lambda word: unpack_rows([word], bits, k)[0].tolist()}, {"o": coords})


def take_patch_case(params, events, *, idle=0.0, backpressure=0.0, seed=0):
    """A pixel stream (model.video events) through TakePatch."""
    items, frames, errors, last_error = take_patch_items(events, params)
    layout, video = patch_item_layout(params), video_layout(params)
    inputs = [("i", pack(video, {"pixel": px, "sof": int(a), "eol": int(b), "eof": int(c)})) for px, a, b, c in events]
    expected = [pack(layout, {"patch": list(it.patch), "tag": {
        "row": it.row, "col": it.col, "first": int(it.first), "last": int(it.last),
        "border": int(it.border), "error": int(it.error)}}) for it in items]
    config = BenchConfig(inputs=inputs, outputs={"o": len(items)}, idle=idle,
                         backpressure=backpressure, seed=seed,
                         max_cycles=20 * (len(inputs) + len(items) + 100),
                         probes=["status.frames", "status.errors", "status.last_error",
                                 "status.in_frame"])
    return Case(config, {"o": expected}, {"o": lambda w: _describe(layout, w)},
                {"o": [(it.row, it.col) for it in items]},
                {"status.frames": frames, "status.errors": errors,
                 "status.last_error": int(last_error), "status.in_frame": 0})


def _describe(layout, word):
    value = unpack(layout, word)
    tag = value.tag
    return {"row": tag.row, "col": tag.col, "first": tag.first, "last": tag.last,
            "border": tag.border, "error": tag.error,
            "patch": [value.patch[t] for t in range(len(value.patch))]}


def reload_writes(n, dictionary):
    """Writes that load a whole dictionary before the n-th patch."""
    return [(n, k, int(f)) for k, f in enumerate(dictionary.fields)]


def extractor_case(params, dictionary, frames_or_events, *, loads=(), idle=0.0,
                   backpressure=0.0, seed=0):
    """A pixel stream through FeatureExtractor: the PFV of every item.

    `frames_or_events`: a list of frames (2-D arrays) and/or event lists
    (model.video). `loads` = [(frame index, dictionary, not_before cycle)]:
    a whole dictionary written and committed (commit on the last write).
    not_before None: written before that frame's first pixel is offered, so
    that frame already sees it. A cycle: the writes are offered from that
    cycle on, independently of the video (which must still be inside that
    frame when the commit arrives): the frames after it see the new fields.
    """
    layout = pfv_layout(params, pixel_tag_layout(params))
    video = video_layout(params)
    load_layout = field_load_layout(params)
    active = {0: dictionary}
    inputs, expected, coords = [], [], []
    for n, events in enumerate(frames_or_events):
        for at, new, not_before in loads:
            if at == n:
                last = new.num_fields - 1
                inputs += [("load", pack(load_layout, {"index": k, "field": int(fv),
                                                       "commit": int(k == last)}), *(() if not_before is None else (not_before,)))
                           for k, fv in enumerate(new.fields)]
                active[n + (not_before is not None)] = new
        current = active[max(k for k in active if k <= n)]
        if hasattr(events, "shape"):                 # a well-formed frame: the fast path
            words_in, words_out, where = _frame_words(params, events, current, video, layout)
            inputs += [("i", w) for w in words_in]
            expected += words_out
            coords += where
            continue
        inputs += [("i", pack(video, {"pixel": px, "sof": int(a), "eol": int(b),
                                      "eof": int(c)}))
                   for px, a, b, c in events]
        items = take_patch_items(events, params)[0]
        codes = binarize_patches(np.array([it.patch for it in items]).reshape(-1, params.patch_bits),
                                 params) if items else np.zeros(0, np.uint64)
        pfv = pfv_of_codes(codes, current, params)
        for it, vec in zip(items, pfv):
            bits = 0 if it.border else int.from_bytes(vec.tobytes(), "little")
            expected.append(pack(layout, {"pfv": bits, "tag": {
                "row": it.row, "col": it.col, "first": int(it.first), "last": int(it.last),
                "border": int(it.border), "error": int(it.error)}}))
            coords.append((it.row, it.col))
    limit = 30 * params.cycles_per_pixel * (len(inputs) + 2 * len(expected) + 200)
    config = BenchConfig(inputs=inputs, outputs={"o": len(expected)}, idle=idle,
                         backpressure=backpressure, seed=seed,
                         lanes=any(nb is not None for *_, nb in loads), max_cycles=limit)
    return Case(config, {"o": expected}, {"o": lambda w: _describe_pfv(layout, w)},
                {"o": coords})


def _frame_words(params, frame, dictionary, video, layout):
    """Input and expected output words of a well-formed frame, from the PFV
    volume of model.extract (a second path besides model.video)."""
    frame = np.asarray(frame)
    h, w = frame.shape
    rows, cols = np.divmod(np.arange(h * w), w)
    vin = {name: video[name].offset for name in ("pixel", "sof", "eol", "eof")}
    flat = frame.reshape(-1).astype(np.int64)
    words_in = (flat << vin["pixel"]) | ((rows == 0) & (cols == 0)).astype(np.int64) << vin["sof"] \
        | (cols == w - 1).astype(np.int64) << vin["eol"] \
        | ((rows == h - 1) & (cols == w - 1)).astype(np.int64) << vin["eof"]
    volume = extract_pfv(frame, dictionary, params).reshape(h * w, -1)
    a, size = params.patch_anchor, params.patch_size
    border = (rows < a) | (cols < a) | (rows > h - size + a) | (cols > w - size + a)
    tag, tag_at = layout["tag"].shape, layout["tag"].offset
    tag_words = (rows << tag["row"].offset) | (cols << tag["col"].offset) \
        | ((rows == 0) & (cols == 0)).astype(np.int64) << tag["first"].offset \
        | ((rows == h - 1) & (cols == w - 1)).astype(np.int64) << tag["last"].offset \
        | border.astype(np.int64) << tag["border"].offset
    pfv_at = layout["pfv"].offset
    words_out = [(int.from_bytes(v.tobytes(), "little") << pfv_at) | (int(t) << tag_at)
                 for v, t in zip(volume, tag_words)]
    return [int(x) for x in words_in], words_out, list(zip(rows.tolist(), cols.tolist()))


def _largest_request_cycles(params):
    return summer_cycles([(params.max_quadrant, params.max_quadrant)] * 4, params.sum_lanes)


def _describe_pfv(layout, word):
    value = unpack(layout, word)
    tag = value.tag
    return {"row": tag.row, "col": tag.col, "first": tag.first, "last": tag.last,
            "border": tag.border, "error": tag.error, "pfv": hex(value.pfv)}


def pool_case(params, volume, rects, *, tag_bits=8, idle=0.0, backpressure=0.0, seed=0,
              via_stream=False):
    """Requests over one frame's PFV volume through FramePooler.

    The memory starts with the volume (or, `via_stream`, receives it first as
    the extractor's item stream). Results: pool_features for good rectangles,
    FV = 0 and the code of check_requests for the others.
    """
    from amaranth.hdl import unsigned
    h, w = volume.shape[:2]
    rects = np.asarray(rects, np.int64).reshape(-1, 4)
    # the request ports hold row_bits / col_bits: corners beyond wrap, as the hardware sees them
    rects = rects & np.array([(1 << params.row_bits) - 1, (1 << params.col_bits) - 1] * 2)
    errors = check_requests(rects, (h, w), params)
    fvs = np.zeros((len(rects), params.feature_len), np.int64)
    good = errors == 0
    if good.any():
        fvs[good] = pool_features(volume, rects[good], params)
    words = [int.from_bytes(v.tobytes(), "little") for v in volume.reshape(h * w, -1)]
    memory = [0] * (params.max_width * params.max_height)
    for n, word in enumerate(words):
        memory[(n // w) * params.max_width + n % w] = word
    req, res = request_layout(params, unsigned(tag_bits)), result_layout(params, unsigned(tag_bits))
    limit = (1 << tag_bits) - 1
    inputs = []
    if via_stream:
        item = pfv_layout(params, pixel_tag_layout(params))
        inputs = [("pfv", pack(item, {"pfv": word, "tag": {
            "row": n // w, "col": n % w, "first": int(n == 0), "last": int(n == h * w - 1)}})) for n, word in enumerate(words)]
    inputs += [("i", pack(req, {"r0": int(r0), "c0": int(c0), "r1": int(r1), "c1": int(c1),
                                "tag": n & limit}))
               for n, (r0, c0, r1, c1) in enumerate(rects)]
    fv_words = pack_rows(fvs, params.fv_bits) if len(rects) else []
    err_at, tag_at = res["error"].offset, res["tag"].offset
    expected = [fv | (int(e) << err_at) | ((n & limit) << tag_at)
                for n, (fv, e) in enumerate(zip(fv_words, errors))]
    budget = len(rects) * _largest_request_cycles(params) + len(inputs)
    config = BenchConfig(inputs=inputs, outputs={"o": len(rects)}, idle=idle,
                         backpressure=backpressure, seed=seed, max_cycles=4 * budget + 1000)
    decode = lambda word: {"error": (word >> err_at) & 3, "tag": word >> tag_at,
                           "fv": unpack_rows([word & ((1 << err_at) - 1)], params.fv_bits,
                                             params.feature_len)[0].tolist()}
    case = Case(config, {"o": expected}, {"o": decode},
                {"o": [tuple(r) for r in rects.tolist()]})
    case.memory = None if via_stream else memory
    case.frame_size = None if via_stream else (w, h)
    return case


def region_case(params, volume, rects, model, *, want_fv=None, tag_bits=8, idle=0.0,
                backpressure=0.0, seed=0):
    """Requests over a stored frame through RegionClassifier (model preloaded).

    Expected: model.likelihoods / labels of pool_features (FV = 0 for a request
    with an error), the FV where want_fv, the error code and the tag.
    """
    from amaranth.hdl import unsigned
    h, w = volume.shape[:2]
    rects = np.asarray(rects, np.int64).reshape(-1, 4)
    rects = rects & np.array([(1 << params.row_bits) - 1, (1 << params.col_bits) - 1] * 2)
    errors = check_requests(rects, (h, w), params)
    fvs = np.zeros((len(rects), params.feature_len), np.int64)
    if (errors == 0).any():
        fvs[errors == 0] = pool_features(volume, rects[errors == 0], params)
    want = np.ones(len(rects), int) if want_fv is None else np.asarray(want_fv, int)
    cl, labels = model.likelihoods(fvs), model.labels(fvs)
    rows = len(model.bias)
    req = region_request_layout(params, unsigned(tag_bits))
    res = region_result_layout(params, unsigned(tag_bits))
    limit = (1 << tag_bits) - 1
    inputs = [("i", pack(req, {"r0": int(r0), "c0": int(c0), "r1": int(r1), "c1": int(c1),
                               "tag": {"want_fv": int(want[n]), "tag": n & limit}})) for n, (r0, c0, r1, c1) in enumerate(rects)]
    expected = []
    for n in range(len(rects)):
        likelihoods = [int(v) for v in cl[n]] + [0] * (params.num_classes - rows)
        expected.append(pack(res, {
            "likelihoods": likelihoods, "label": int(labels[n]), "fv": fvs[n].tolist(),
            "want_fv": int(want[n]), "tag": {"error": int(errors[n]), "tag": n & limit},
        }))
    memory = [0] * (params.max_width * params.max_height)
    for n, v in enumerate(volume.reshape(h * w, -1)):
        memory[(n // w) * params.max_width + n % w] = int.from_bytes(v.tobytes(), "little")
    config = BenchConfig(inputs=inputs, outputs={"o": len(rects)}, idle=idle,
                         backpressure=backpressure, seed=seed,
                         max_cycles=8 * (len(rects) * (_largest_request_cycles(params) + params.num_classes *
                                                       params.feature_len + 50) + 1000))
    decode = lambda word: {"label": unpack(res, word).label,
                           "error": unpack(res, word).tag.error}
    case = Case(config, {"o": expected}, {"o": decode}, {"o": [tuple(r) for r in rects.tolist()]})
    case.memory, case.frame_size = memory, (w, h)
    return case


def pfv_items(params, volume, *, error_at=None):
    """The extractor's item stream of one frame's PFV volume, as words; with
    `error_at` = n, the frame breaks off after n items with an error item."""
    item = pfv_layout(params, pixel_tag_layout(params))
    tag = item["tag"].offset
    at = {name: tag + item["tag"].shape[name].offset for name in ("row", "col", "first", "last",
                                                                  "border", "error")}
    h, w = volume.shape[:2]
    words = [int.from_bytes(v.tobytes(), "little") << item["pfv"].offset
             for v in volume.reshape(h * w, -1)]
    count = len(words) if error_at is None else error_at
    out = [words[n] | (n // w) << at["row"] | (n % w) << at["col"] | int(n == 0) << at["first"]
           | int(error_at is None and n == h * w - 1) << at["last"] for n in range(count)]
    if error_at is not None:
        out.append(1 << at["last"] | 1 << at["border"] | 1 << at["error"])
    return out


def _frame_items(params, frames):
    """The PFV items of frames [volume or (volume, error_at)], and each frame as
    stored: a frame broken off after `error_at` items keeps the rows before the
    row of its last item (docs/spec.md section 10)."""
    inputs, stored = [], []
    for frame in frames:
        volume, error_at = frame if isinstance(frame, tuple) else (frame, None)
        inputs += [("pfv", word) for word in pfv_items(params, volume, error_at=error_at)]
        rows = volume.shape[0] if error_at is None else max(0, error_at - 1) // volume.shape[1]
        stored.append(volume[:rows])
    return inputs, stored


def band_case(params, frames, groups, *, tag_bits=8, idle=0.0, backpressure=0.0, seed=0,
              probes=True):
    """Frames through BandPoolerBench and one group of requests per frame.

    `frames` = [volume or (volume, error_at)]: a frame broken off after
    `error_at` items keeps its complete rows. The PFV items and the requests
    run as two independent lanes, so requests meet frames still coming in.
    Expected: model.store.group_results; the memory model must see no Avalon
    rule broken, and every group must finish.
    """
    from amaranth.hdl import unsigned
    gtag = group_tag_layout(unsigned(tag_bits))
    req, res = request_layout(params, gtag), result_layout(params, gtag)
    limit = (1 << tag_bits) - 1
    mask = np.array([(1 << params.row_bits) - 1, (1 << params.col_bits) - 1] * 2)
    inputs, stored = _frame_items(params, frames)
    rects_all = []
    groups = [np.asarray(g, np.int64).reshape(-1, 4) & mask for g in groups]
    expected, n = [], 0
    for g, ((fvs, codes), rects) in enumerate(zip(group_results(stored, groups, params), groups)):
        if not len(rects):
            raise ValueError(f"group {g} is empty: a group has at least its last request")
        fv_words = pack_rows(fvs, params.fv_bits)
        for k, (r0, c0, r1, c1) in enumerate(rects.tolist()):
            tag = {"tag": n & limit, "last": int(k == len(rects) - 1)}
            inputs.append(("i", pack(req, {"r0": r0, "c0": c0, "r1": r1, "c1": c1, "tag": tag})))
            expected.append(pack(res, {"error": int(codes[k]), "tag": tag})
                            | fv_words[k])
            rects_all.append((g, r0, c0, r1, c1))
            n += 1
    err_at, tag_at = res["error"].offset, res["tag"].offset
    budget = n * _largest_request_cycles(params) + 4 * len(inputs)
    config = BenchConfig(inputs=inputs, outputs={"o": n}, idle=idle, backpressure=backpressure,
                         seed=seed, max_cycles=4 * budget + 5000, lanes=True,
                         drain_cycles=256 + 4 * params.max_width,    # the last group closes
                         probes=["violations", "groups"] if probes else [])
    decode = lambda word: {"error": (word >> err_at) & 3, "tag": word >> tag_at,
                           "fv": unpack_rows([word & ((1 << err_at) - 1)], params.fv_bits,
                                             params.feature_len)[0].tolist()}
    case = Case(config, {"o": expected}, {"o": decode}, {"o": rects_all},
                probes={"violations": 0, "groups": len(groups) & 0xFFFF} if probes else {})
    return case


def region_band_case(params, frames, groups, model, *, want_fv=None, tag_bits=8, idle=0.0,
                     backpressure=0.0, seed=0):
    """Frames and groups of requests through RegionClassifier(store="band") on
    the memory model (model preloaded). Expected: model.store.group_results,
    classified by `model` (FV = 0 for a request with an error), the FV where
    want_fv, the error code, the tag and the group's last flag."""
    from amaranth.hdl import unsigned
    req = region_request_layout(params, unsigned(tag_bits), "band")
    res = region_result_layout(params, unsigned(tag_bits), "band")
    limit = (1 << tag_bits) - 1
    mask = np.array([(1 << params.row_bits) - 1, (1 << params.col_bits) - 1] * 2)
    inputs, stored = _frame_items(params, frames)
    groups = [np.asarray(g, np.int64).reshape(-1, 4) & mask for g in groups]
    rows = len(model.bias)
    expected, rects_all, n = [], [], 0
    for g, ((fvs, codes), rects) in enumerate(zip(group_results(stored, groups, params), groups)):
        cl, labels = model.likelihoods(fvs), model.labels(fvs)
        for k, (r0, c0, r1, c1) in enumerate(rects.tolist()):
            want = 1 if want_fv is None else int(want_fv[n])
            last = int(k == len(rects) - 1)
            inputs.append(("i", pack(req, {"r0": r0, "c0": c0, "r1": r1, "c1": c1, "tag": {
                "tag": {"want_fv": want, "tag": n & limit}, "last": last}})))
            expected.append(pack(res, {
                "likelihoods": [int(v) for v in cl[k]] + [0] * (params.num_classes - rows),
                "label": int(labels[k]), "fv": fvs[k].tolist(),
                "want_fv": want,
                "tag": {"error": int(codes[k]), "tag": n & limit, "last": last},
            }))
            rects_all.append((g, r0, c0, r1, c1))
            n += 1
    budget = n * (_largest_request_cycles(params) + params.num_classes * params.feature_len)
    config = BenchConfig(inputs=inputs, outputs={"o": n}, idle=idle, backpressure=backpressure,
                         seed=seed, max_cycles=4 * (budget + 4 * len(inputs)) + 5000,
                         lanes=True, drain_cycles=256 + 4 * params.max_width,
                         probes=["violations"])
    decode = lambda word: {"label": unpack(res, word).label,
                           "error": unpack(res, word).tag.error,
                           "tag": unpack(res, word).tag.tag}
    return Case(config, {"o": expected}, {"o": decode}, {"o": rects_all},
                probes={"violations": 0})
