"""The `brfcore` command: learn, extract, simulate, emit Verilog, benchmark, demo."""

import argparse
import json
import sys

from . import cli_detect, cli_track
from .params import CoreParams

SIMULATORS = ("amaranth", "icarus", "verilator")


def _size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r} is not WIDTHxHEIGHT") from None
    return w, h


def _dictionary(path, params):
    from .model import Dictionary, default_dictionary
    return (Dictionary.load(path) if path else default_dictionary()).check(params)


def load_image(name_or_path):
    """A bundled image by name, or an image file, as 8-bit grey."""
    from .model.images import TRAINING_IMAGES, bundled_image, to_grey
    if name_or_path in TRAINING_IMAGES:
        return bundled_image(name_or_path)
    from skimage.io import imread
    return to_grey(imread(name_or_path))


def crop(image, size):
    """The centre `size` = (width, height) of an image; an image smaller than
    that is first resampled (aspect kept) to cover it."""
    import numpy as np
    w, h = size
    if w > image.shape[1] or h > image.shape[0]:
        from skimage.transform import resize
        scale = max(w / image.shape[1], h / image.shape[0])
        shape = (int(np.ceil(image.shape[0] * scale)), int(np.ceil(image.shape[1] * scale)))
        image = np.clip(np.round(resize(image, shape, anti_aliasing=True,
                                        preserve_range=True)), 0, 255).astype(np.uint8)
    top, left = (image.shape[0] - h) // 2, (image.shape[1] - w) // 2
    return image[top:top + h, left:left + w]


def _emit(doc, as_json):
    if as_json:
        print(json.dumps(doc))
    else:
        for key, value in doc.items():
            print(f"{key}: {value}")


def cmd_learn(args):
    from .model import learn_dictionary
    params = CoreParams(patch_size=args.patch_size, num_fields=args.fields)
    d = learn_dictionary(params, num_patches=args.patches, seed=args.seed)
    d.save(args.output)
    print(f"wrote {args.output}: K = {d.num_fields}, W = {d.patch_size}, "
          f"{d.meta['distinct_patches']} distinct patches of {args.patches}")


def cmd_extract(args):
    import numpy as np
    from .model import extract_pfv
    params = CoreParams()
    frame = load_image(args.image)
    volume = extract_pfv(frame, _dictionary(args.dictionary, params), params)
    np.save(args.output, volume)
    print(f"wrote {args.output}: PFV volume {volume.shape} uint8 "
          f"(bit k of pixel (r, c) is bit k%8 of volume[r, c, k//8])")


def cmd_sim_distance(args):
    from .hdl.distance import PatchDistance
    from .sim.cases import compare, distance_case, run_case
    params = CoreParams()
    dictionary = _dictionary(args.dictionary, params)
    frame = crop(load_image(args.image), args.size)
    case = distance_case(params, dictionary, frame, idle=args.idle,
                         backpressure=args.backpressure, seed=args.seed)
    dut = PatchDistance(params, dictionary=dictionary)
    result = run_case(case, dut, args.simulator, waves=args.waves)
    mismatches, first = compare(case, result)
    n = len(case.expected["o"])
    lat = [o - i for i, o in zip(result.input_cycles, result.output_cycles["o"])]
    doc = {"simulator": args.simulator, "patches": n, "mismatches": mismatches,
           "cycles": result.cycles, "cycles_per_patch": round(result.cycles / n, 4),
           "latency_cycles": min(lat), "latency_model": dut.latency,
           "idle": args.idle, "backpressure": args.backpressure,
           "protocol_violations": len(result.violations)}
    if first:
        doc["first_mismatch"] = {"row_col": first[0].coord, "expected": first[0].expected,
                                 "got": first[0].got}
    if args.waves:
        doc["waves"] = args.waves
    _emit(doc, args.json)
    return 1 if mismatches or result.violations else 0


def cmd_sim_extract(args):
    from .hdl.extractor import FeatureExtractor
    from .sim.cases import compare, extractor_case, run_case
    params = CoreParams()
    dictionary = _dictionary(args.dictionary, params)
    frame = crop(load_image(args.image), args.size)
    dut = FeatureExtractor(params, dictionary=dictionary, fold=args.fold)
    case = extractor_case(params, dictionary, [frame], idle=args.idle,
                          backpressure=args.backpressure, seed=args.seed,
                          cycles_per_pixel=dut.cycles_per_pixel)
    result = run_case(case, dut, args.simulator, waves=args.waves)
    mismatches, first = compare(case, result)
    doc = {"simulator": args.simulator, "size": f"{frame.shape[1]}x{frame.shape[0]}",
           "fold": args.fold or params.num_fields,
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
    _emit(doc, args.json)
    return 1 if mismatches or result.violations else 0


def pool_requests(shape, count, window, step, seed):
    """`count` random rectangles of every size (some outside the frame,
    inverted or too large) and the detection pattern: window x window boxes
    every `step` pixels."""
    import numpy as np
    rng = np.random.default_rng(seed)
    h, w = shape
    r0, c0 = rng.integers(0, h, count), rng.integers(0, w, count)
    r1 = r0 + rng.integers(-2, 70, count)
    c1 = c0 + rng.integers(-2, 70, count)
    rects = np.stack([r0, c0, np.clip(r1, 0, h + 3), np.clip(c1, 0, w + 3)], 1)
    rects[:count // 10, 2:] = rects[:count // 10, 2:].clip(max=[h - 1, w - 1])   # borders
    from .model.detect import sliding_windows
    return np.concatenate([rects, sliding_windows(shape, window, step)])


def cmd_sim_pool(args):
    import numpy as np
    from amaranth.hdl import unsigned
    from .model import extract_pfv
    from .model.pool import check_requests
    from .sim.cases import compare, run_case
    params = CoreParams(band_lines=args.band_lines, sum_lanes=args.sum_lanes)
    frame = crop(load_image(args.image), args.size)
    volume = extract_pfv(frame, _dictionary(args.dictionary, params), params)
    rects = pool_requests(frame.shape, args.requests, args.window, args.step, args.seed)
    if args.windows is not None:
        rects = rects[:args.requests + args.windows]
    if args.store == "band" and not args.unsorted:
        rects = rects[np.argsort(rects[:, 0], kind="stable")]    # the order the band serves best
    if args.store == "band":
        case, result, extra = _sim_band_pool(args, params, frame, volume, rects)
        err_at, tag_at = _result_fields(params, unsigned(8), band=True)
    else:
        from .hdl.pooler import FramePooler
        from .sim.cases import pool_case
        case = pool_case(params, volume, rects, via_stream=True, idle=args.idle,
                         backpressure=args.backpressure, seed=args.seed)
        result = run_case(case, FramePooler(params, tag=unsigned(8)), args.simulator,
                          waves=args.waves)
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
    _emit(doc, args.json)
    return 1 if mismatches or result.violations else 0


def _result_fields(params, tag, *, band):
    from .hdl.band_pooler import group_tag_layout
    from .hdl.summation import result_layout
    layout = result_layout(params, group_tag_layout(tag) if band else tag)
    return layout["error"].offset, layout["tag"].offset


def _sim_band_pool(args, params, frame, volume, rects):
    """The frame's PFV stream into external memory, then one group of requests."""
    from amaranth.hdl import unsigned
    from .model.store import band_schedule, request_cycles
    from .sim.cases import band_case, run_case
    from .sim.memory_model import BandPoolerBench, MemoryTiming
    timing = MemoryTiming(wait=args.mem_wait, latency=args.mem_latency, spread=args.mem_spread)
    case = band_case(params, [volume], [rects], idle=args.idle, backpressure=args.backpressure,
                     seed=args.seed)
    case.config.lanes = False
    result = run_case(case, BandPoolerBench(params, tag=unsigned(8), timing=timing),
                      args.simulator, waves=args.waves)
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


def _core(params, args):
    """The IP core with its build-time contents: the dictionary (default: the
    embedded one) and an empty class matrix, both reloadable at run time."""
    from .hdl.core import Core
    return Core(params, dictionary=_dictionary(args.dictionary, params), fold=args.fold)


def cmd_verilog(args):
    from .hdl.distance import PatchDistance
    from .hdl.extractor import FeatureExtractor
    from .sim.cocotb_run import emit_verilog
    params = CoreParams()
    name = args.name or f"brfcore_{args.block}"
    if args.block == "core":
        dut = _core(params, args)
    else:
        block = {"distance": PatchDistance, "extract": FeatureExtractor}[args.block]
        kwargs = {"fold": args.fold} if args.block == "extract" else {}
        dut = block(params, dictionary=_dictionary(args.dictionary, params), **kwargs)
    text = emit_verilog(dut, name=name)
    with open(args.output, "w") as f:
        f.write(text)
    print(f"wrote {args.output}: module {name}")


def cmd_quartus(args):
    """The core's Quartus project tree, Platform Designer component and memory images."""
    from .fpga_flow import DEFAULT_CLASSIFIER, write_core_project
    params = CoreParams()
    out, images, classifier = write_core_project(
        _core(params, args), args.output, dictionary=_dictionary(args.dictionary, params),
        pixel_mhz=args.pixel_mhz, core_mhz=args.core_mhz)
    print(f"wrote {out}: brfcore_core.qsf/.sdc/.v, build scripts, brfcore_core_hw.tcl, "
          f"{len(images)} memory images in mem/ (the dictionary, and the default "
          f"classifier: {DEFAULT_CLASSIFIER}, {len(classifier.coefs)} of "
          f"{params.num_classes} rows)")


def cmd_registers(args):
    from .registers import render_c_header, render_markdown
    params = CoreParams()
    text = render_markdown(params) if args.format == "markdown" else render_c_header(params)
    with open(args.output, "w") as f:
        f.write(text)
    print(f"wrote {args.output}")


def cmd_bench(args):
    from . import bench
    from . import bench_classify
    from . import bench_detect
    doc = {"model": bench.bench_model, "exactness": bench.bench_exactness,
           "band": bench.bench_band, "classify": bench_classify.run_from_args,
           "core": bench.bench_core, "detect": bench_detect.run_from_args,
           "tracking": cli_track.bench_from_args}[args.what](args)
    _emit(doc, args.json)


def cmd_resources(args):
    from . import resources
    make = {"extract": resources.resources_extract, "pool": resources.resources_pool,
            "classify": resources.resources_classify, "core": resources.resources_core}[args.what]
    doc = make()
    if args.report:
        from pathlib import Path
        out = Path(args.report)
        out.mkdir(parents=True, exist_ok=True)
        (out / "resources.json").write_text(json.dumps(doc, indent=2) + "\n")
        if args.what == "core":
            (out / "resources.md").write_text(resources.resources_markdown(doc))
    _emit(doc, args.json)


def cmd_demo(args):
    from .demo import run_demo
    return run_demo(args.out, simulator=args.simulator, core_simulator=args.core_simulator,
                    fpga=not args.no_fpga)


def parser():
    from . import bench_classify
    top = argparse.ArgumentParser(prog="brfcore", description=__doc__)
    sub = top.add_subparsers(dest="command", required=True)

    p = sub.add_parser("learn", help="learn a dictionary of binary receptive fields")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--patches", type=int, default=1_000_000)
    p.add_argument("--fields", type=int, default=100, help="K")
    p.add_argument("--patch-size", type=int, default=4, help="W")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=cmd_learn)

    p = sub.add_parser("extract", help="PFV volume of an image (golden model) to .npy")
    p.add_argument("image", help="an image file or a bundled image name (camera, ...)")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--dictionary", help="dictionary JSON (default: the embedded one)")
    p.set_defaults(run=cmd_extract)

    p = sub.add_parser("sim", help="run a hardware block in simulation against the model")
    p.add_argument("block", choices=["distance", "extract", "pool"])
    p.add_argument("--fold", type=int, default=None,
                   help="extract: distance units (1..K, default K: a pixel per clock)")
    p.add_argument("--requests", type=int, default=200, help="pool: random rectangles")
    p.add_argument("--window", type=int, default=64, help="pool: detection window side")
    p.add_argument("--step", type=int, default=8, help="pool: detection window step")
    p.add_argument("--windows", type=int, default=None,
                   help="pool: keep only the first N detection windows")
    p.add_argument("--store", choices=["band", "frame"], default="band",
                   help="pool: PFVs through external memory and an R-line band (the paper's), "
                        "or a whole frame in internal memory")
    p.add_argument("--band-lines", type=int, default=None, help="pool: R (default 64)")
    p.add_argument("--sum-lanes", type=int, default=CoreParams.sum_lanes,
                   help=f"pool: pixels summed per cycle (default {CoreParams.sum_lanes}; the paper 2)")
    p.add_argument("--unsorted", action="store_true",
                   help="pool: keep the requests in their random order (default: by top row)")
    p.add_argument("--mem-latency", type=int, default=20, help="pool: memory read latency")
    p.add_argument("--mem-wait", type=int, default=0, help="pool: waitrequest chance /256")
    p.add_argument("--mem-spread", type=int, default=0,
                   help="pool: extra random read latency 0..N (N = 2^n - 1)")
    p.add_argument("--simulator", choices=SIMULATORS, default="amaranth")
    p.add_argument("--image", default="camera")
    p.add_argument("--size", type=_size, default=(32, 16),
                   help="WIDTHxHEIGHT centre crop (resampled up if the image is smaller)")
    p.add_argument("--idle", type=float, default=0.0)
    p.add_argument("--backpressure", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dictionary")
    p.add_argument("--waves", metavar="PATH",
                   help="write the trace there (VCD; FST from Icarus)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=lambda a: {"extract": cmd_sim_extract, "pool": cmd_sim_pool,
                                  "distance": cmd_sim_distance}[a.block](a))

    p = sub.add_parser("verilog", help="emit a block's Verilog (core: the IP core)")
    p.add_argument("block", choices=["core", "distance", "extract"])
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--name", help="module name (default brfcore_BLOCK)")
    p.add_argument("--fold", type=int, default=None, help="extract: distance units")
    p.add_argument("--dictionary")
    p.set_defaults(run=cmd_verilog)

    p = sub.add_parser("quartus", help="Quartus project tree of the core (no Quartus needed)")
    p.add_argument("-o", "--output", default="build/quartus")
    p.add_argument("--pixel-mhz", type=float, default=20.0)
    p.add_argument("--core-mhz", type=float, default=300.0)
    p.add_argument("--fold", type=int, default=None, help="distance units")
    p.add_argument("--dictionary")
    p.set_defaults(run=cmd_quartus)

    p = sub.add_parser("registers", help="the register map as Markdown or a C header")
    p.add_argument("format", choices=["markdown", "c-header"])
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(run=cmd_registers)

    p = sub.add_parser("bench", help="benchmarks, each a JSON object with --json")
    benches = p.add_subparsers(dest="what", required=True, metavar="WHAT")

    def bench(name, text):
        b = benches.add_parser(name, help=text, description=text)
        b.add_argument("--json", action="store_true")
        b.set_defaults(run=cmd_bench)
        return b

    def windows(b):
        b.add_argument("--window", type=int, default=64, help="detection window side")
        b.add_argument("--step", type=int, default=8, help="detection window step")

    def sequences(b, default):
        b.add_argument("--data", required=True, help="a folder of sequences in the "
                                                     "MILTrack layout (e.g. ../shared/data/tracking)")
        b.add_argument("--sequences", nargs="+", default=None,
                       help=f"the sequences under --data (default: {default})")
        b.add_argument("--backend", default="model",
                       help="the driver backend (model, amaranth, icarus, verilator)")

    b = bench("model", "PFV volume of a 640x512 frame vs scikit-image LBP")
    b.add_argument("--repeat", type=int, default=15)
    bench("exactness", "integer PFV vs the real-valued rule, bits per million")
    b = bench("band", "band store cycles by R and memory latency")
    b.add_argument("--band-lines", type=int, nargs="+", default=[64, 72, 80, 128],
                   help="R values to compare")
    b.add_argument("--latency", type=int, nargs="+", default=[20, 100],
                   help="memory read latencies (cycles)")
    windows(b)
    b = bench("core", "the emitted core on a real frame with detection windows")
    b.add_argument("--simulator", choices=SIMULATORS, default="verilator")
    b.add_argument("--windows", type=int, default=20000, help="detection requests")
    b.add_argument("--size", type=_size, default=(640, 512), help="frame WIDTHxHEIGHT")
    b.add_argument("--mem-latency", type=int, default=20, help="memory read latency")
    windows(b)
    bench_classify.add_arguments(benches.add_parser(
        "classify", help="Fig. 5 and Fig. 6: CIFAR-10, KTH-TIPS, LBP",
        description=bench_classify.__doc__.split("\n\n")[0])).set_defaults(run=cmd_bench)
    b = bench("detect", "face detection on annotated sequences, ours and the LBP cascade")
    sequences(b, "the face sequences")
    cli_detect.add_bench_arguments(b)
    b = bench("tracking", "tracking on MILTrack-layout sequences, ours and OpenCV's")
    sequences(b, "all")
    cli_track.add_bench_arguments(b)

    cli_track.add_commands(sub)

    p = sub.add_parser("resources", help="yosys resource estimates (Cyclone V ALM family)")
    p.add_argument("what", choices=["extract", "pool", "classify", "core"])
    p.add_argument("--report", metavar="DIR",
                   help="also write DIR/resources.json (and, for core, resources.md)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=cmd_resources)

    p = sub.add_parser("demo", help="the end-to-end demo; writes a report")
    p.add_argument("--out", default="build/demo")
    p.add_argument("--simulator", choices=SIMULATORS, default="amaranth")
    p.add_argument("--core-simulator", choices=SIMULATORS + ("model",), default="verilator",
                   help="the simulator of the whole core's run")
    p.add_argument("--no-fpga", action="store_true", help="skip the Quartus tree")
    p.set_defaults(run=cmd_demo)
    cli_detect.add_commands(sub)
    return top


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        return args.run(args) or 0
    except (ValueError, TypeError, OSError) as e:
        print(f"brfcore: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
