"""The `brfcore sim` commands: one block of the core in simulation (Amaranth,
Icarus or Verilator) against the golden model, on a crop of a real image.

Each returns its document (mismatches, cycles, latency beside the block's
cycle model, protocol violations) and the exit status: 1 on a mismatch or a
protocol violation.
"""

import numpy as np
from amaranth.hdl import unsigned

from ..arguments import dictionary as dictionary_of
from ..arguments import emit
from ..hdl.distance import PatchDistance
from ..hdl.extractor import FeatureExtractor
from ..hdl.pooler import FramePooler
from ..model import extract_pfv
from ..model.images import crop, load_image
from ..model.pool import check_requests, sliding_windows
from ..model.store import band_schedule, request_cycles
from ..outputs import check_output, replacing_path
from ..params import CoreParams
from ..sim.cases import band_case, compare, distance_case, extractor_case, pool_case, run_case
from ..sim.memory_model import BandPoolerBench, MemoryTiming
from ..hdl.layouts import group_tag_layout, result_layout

__all__ = ["simulate_distance", "simulate_extract", "simulate_pool", "pool_requests",
           "pipeline_latency", "check_size"]


def check_size(params, size):
    """Refuse a WIDTHxHEIGHT frame the build cannot take (before simulating:
    the core drops such a frame, so its simulation could only time out)."""
    w, h = size
    p = params.patch_size
    if not (p <= w <= params.max_width and p <= h <= params.max_height):
        raise ValueError(f"size {w}x{h} is not a frame of this build: allowed {p}x{p} .. "
                         f"{params.max_width}x{params.max_height} (patch_size .. max_width x "
                         f"max_height); the core would drop it")


def _run(case, dut, args):
    """run_case with the trace (--waves) written under a temporary name and
    renamed into place when the simulation is done."""
    if not args.waves:
        return run_case(case, dut, args.simulator)
    with replacing_path(args.waves) as waves:
        return run_case(case, dut, args.simulator, waves=str(waves))


def simulate_distance(args):
    params = CoreParams(fold=args.fold)
    if args.waves:
        check_output(args.waves)
    dictionary = dictionary_of(args.dictionary, params)
    frame = crop(load_image(args.image), args.size)
    case = distance_case(params, dictionary, frame, idle=args.idle,
                         backpressure=args.backpressure, seed=args.seed)
    dut = PatchDistance(params, dictionary=dictionary)
    result = _run(case, dut, args)
    mismatches, first = compare(case, result)
    n = len(case.expected["o"])
    lat = [o - i for i, o in zip(result.input_cycles, result.output_cycles["o"])]
    doc = {"simulator": args.simulator, "patches": n, "fold": params.fold,
           "mismatches": mismatches,
           "cycles": result.cycles, "cycles_per_patch": round(result.cycles / n, 4),
           "latency_cycles": min(lat), "latency_model": dut.latency,
           "idle": args.idle, "backpressure": args.backpressure,
           "protocol_violations": len(result.violations)}
    if first:
        doc["first_mismatch"] = {"row_col": first[0].coord, "expected": first[0].expected,
                                 "got": first[0].got}
    if args.waves:
        doc["waves"] = args.waves
    emit(doc, args.json)
    return 1 if mismatches or result.violations else 0


def simulate_extract(args):
    params = CoreParams(fold=args.fold)
    check_size(params, args.size)
    if args.waves:
        check_output(args.waves)
    dictionary = dictionary_of(args.dictionary, params)
    frame = crop(load_image(args.image), args.size)
    dut = FeatureExtractor(params, dictionary=dictionary)
    case = extractor_case(params, dictionary, [frame], idle=args.idle,
                          backpressure=args.backpressure, seed=args.seed)
    result = _run(case, dut, args)
    mismatches, first = compare(case, result)
    doc = {"simulator": args.simulator, "size": f"{frame.shape[1]}x{frame.shape[0]}",
           "fold": params.fold,
           "pixels": frame.size, "mismatches": mismatches, "cycles": result.cycles,
           "cycles_per_pixel": round(result.cycles / frame.size, 5),
           **pipeline_latency(params, frame.shape, result),
           "latency_model": dut.latency, "expected_cycles": dut.expected_cycles(
               frame.shape[1], frame.shape[0]) if not (args.idle or args.backpressure) else None,
           "idle": args.idle, "backpressure": args.backpressure,
           "protocol_violations": len(result.violations)}
    if first:
        doc["first_mismatch"] = {"row_col": first[0].coord, "expected": first[0].expected,
                                 "got": first[0].got}
    emit(doc, args.json)
    return 1 if mismatches or result.violations else 0


def pool_requests(shape, count, window, step, seed):
    """`count` random rectangles of every size (some outside the frame,
    inverted or too large) and the detection pattern: window x window boxes
    every `step` pixels."""
    rng = np.random.default_rng(seed)
    h, w = shape
    r0, c0 = rng.integers(0, h, count), rng.integers(0, w, count)
    r1 = r0 + rng.integers(-2, 70, count)
    c1 = c0 + rng.integers(-2, 70, count)
    rects = np.stack([r0, c0, np.clip(r1, 0, h + 3), np.clip(c1, 0, w + 3)], 1)
    rects[:count // 10, 2:] = rects[:count // 10, 2:].clip(max=[h - 1, w - 1])   # borders
    return np.concatenate([rects, sliding_windows(shape, window, step)])


def simulate_pool(args):
    params = CoreParams(band_lines=args.band_lines, sum_lanes=args.sum_lanes)
    check_size(params, args.size)
    if args.waves:
        check_output(args.waves)
    frame = crop(load_image(args.image), args.size)
    volume = extract_pfv(frame, dictionary_of(args.dictionary, params), params)
    rects = pool_requests(frame.shape, args.requests, args.window, args.step, args.seed)
    if args.windows is not None:
        rects = rects[:args.requests + args.windows]
    if args.store == "band" and not args.unsorted:
        rects = rects[np.argsort(rects[:, 0], kind="stable")]    # the order the band serves best
    if args.store == "band":
        case, result, extra = _sim_band_pool(args, params, frame, volume, rects)
        err_at, tag_at = _result_fields(params, unsigned(8), band=True)
    else:
        case = pool_case(params, volume, rects, via_stream=True, idle=args.idle,
                         backpressure=args.backpressure, seed=args.seed)
        result = _run(case, FramePooler(params, tag=unsigned(8)), args)
        err_at, tag_at = _result_fields(params, unsigned(8), band=False)
        extra = {}
    mismatches, first = compare(case, result)
    first_request = result.input_cycles[frame.size]
    cycles = result.cycles - first_request
    errors = check_requests(rects, frame.shape, params)
    doc = {"simulator": args.simulator, "store": args.store,
           "size": f"{frame.shape[1]}x{frame.shape[0]}",
           "requests": len(rects), "mismatches": mismatches, "cycles": cycles,
           "cycles_per_request": round(cycles / max(1, len(rects)), 2),
           "frame_load_cycles": first_request,
           "errors_expected": int((errors != 0).sum()),
           "errors_seen": sum(1 for word in result.outputs["o"] if (word >> err_at) & 3),
           "windows": f"{args.window}x{args.window} step {args.step}", **extra,
           "protocol_violations": len(result.violations)}
    if first:
        doc["first_mismatch"] = {"rect": first[0].coord, "expected_error":
                                 (first[0].expected or {}).get("error"),
                                 "got_error": (first[0].got or {}).get("error")}
    emit(doc, args.json)
    return 1 if mismatches or result.violations else 0


def _result_fields(params, tag, *, band):
    layout = result_layout(params, group_tag_layout(tag) if band else tag)
    return layout["error"].offset, layout["tag"].offset


def _sim_band_pool(args, params, frame, volume, rects):
    """The frame's PFV stream into external memory, then one group of requests."""
    timing = MemoryTiming(wait=args.mem_wait, latency=args.mem_latency, spread=args.mem_spread)
    case = band_case(params, [volume], [rects], idle=args.idle, backpressure=args.backpressure,
                     seed=args.seed)
    case.config.lanes = False
    result = _run(case, BandPoolerBench(params, tag=unsigned(8), timing=timing), args)
    out = result.output_cycles["o"]
    extra = {"band_lines": params.band_lines, "mem_burst": params.mem_burst,
             "mem_pending": params.mem_pending, "mem_timing": timing.__dict__,
             "avalon_violations": result.probes.get("violations"), "model_cycles": None}
    deterministic = not (args.idle or args.backpressure or args.mem_wait or args.mem_spread)
    if deterministic and len(rects) and rects[0][0] == 0 and out:
        model = band_schedule(rects, params, frame.shape, latency=args.mem_latency,
                              start=out[0] - request_cycles(rects[0], params, frame.shape))
        extra["model_cycles"] = int(model[-1] - model[0])
        extra["model_matches"] = [int(c) for c in model] == out
    extra["summer_cycles"] = int(sum(request_cycles(r, params, frame.shape) for r in rects))
    return case, result, extra


def pipeline_latency(params, shape, result):
    """Cycles from the pixel that completes a patch to its PFV, over the
    frame's inner pixels: {"latency_cycles": max, "latency_min": min}."""
    h, w = shape
    a, size = params.patch_anchor, params.patch_size
    lat = []
    out = result.output_cycles["o"]
    for r in range(a, h - size + 1 + a):
        for c in range(a, w - size + 1 + a):
            completing = (r - a + size - 1) * w + (c - a + size - 1)
            lat.append(out[r * w + c] - result.input_cycles[completing])
    return {"latency_cycles": max(lat), "latency_min": min(lat)}
