"""`make demo`: the default dictionary, the PFV volume of a real image, the
binarize + distance block and the whole feature extractor in simulation
against the model; the IP core's Verilog and Quartus tree; a real frame
through the whole emitted core (loads through the registers, video in,
detection requests, classified results) against the golden model; and a
report with the frame's detections."""

import json
import time
from pathlib import Path

import numpy as np

from ...driver import open_core
from ...flows.quartus import write_core_project
from ...hdl.core import Core
from ...hdl.distance import PatchDistance
from ...hdl.extractor import FeatureExtractor
from ...model import default_dictionary, extract_pfv, unpack_pfv
from ...model.exactness import disagreement
from ...model.images import bundled_image
from ...model.pool import sliding_windows
from ...params import CoreParams
from ..detect import non_maximum_suppression, train_face_detector
from ...sim.cases import compare, distance_case, extractor_case, run_case


def run_demo(out_dir, *, simulator="amaranth", region=(24, 16), core_simulator="verilator",
             core_frame=(96, 80), fpga=True):

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params, dictionary = CoreParams(), default_dictionary()
    image = bundled_image("camera")

    start = time.perf_counter()
    volume = extract_pfv(image, dictionary, params)
    extract_ms = 1e3 * (time.perf_counter() - start)
    bits = unpack_pfv(volume, params.num_fields)
    a, w = params.patch_anchor, params.patch_size
    inner = bits[a:image.shape[0] - w + 1 + a, a:image.shape[1] - w + 1 + a]

    top, left = 180, 220                            # the photographer's head and camera
    frame = image[top:top + region[1], left:left + region[0]]
    case = distance_case(params, dictionary, frame, idle=0.2, backpressure=0.2, seed=1)
    start = time.perf_counter()
    dut = PatchDistance(params, dictionary=dictionary)
    result = run_case(case, dut, simulator)
    sim_s = time.perf_counter() - start
    mismatches, _ = compare(case, result)
    exact = disagreement([image], dictionary, params)

    # the whole extraction pipeline: framed video in, one PFV per pixel out
    small = params.replace(max_width=64, max_height=32)
    video = image[top - 4:top + 20, left - 4:left + 36]
    extractor = FeatureExtractor(small, dictionary=dictionary)
    frame_case = extractor_case(small, dictionary, [video, video[:12, :20]], idle=0.2,
                                backpressure=0.2, seed=2)
    start = time.perf_counter()
    frame_result = run_case(frame_case, extractor, simulator)
    frame_s = time.perf_counter() - start
    frame_mismatches, _ = compare(frame_case, frame_result)

    core = _core_run(out, dictionary, core_simulator, core_frame, fpga)

    report = {
        "params": params.as_dict(),
        "dictionary": {"fields": dictionary.num_fields, "patch_size": dictionary.patch_size,
                       "learned_from_patches": dictionary.meta.get("num_patches")},
        "extraction": {"image": "camera", "shape": list(image.shape),
                       "model_ms": round(extract_ms, 2),
                       "active_fraction": round(float(inner.mean()), 4),
                       "active_per_pixel_mean": round(float(inner.sum(-1).mean()), 2),
                       "integer_vs_exact_rule_per_million": exact["vs_exact_per_million"]},
        "hardware": {"block": "PatchDistance (binarize + XOR/popcount)", "simulator": simulator,
                     "region": {"top": top, "left": left, "width": region[0],
                                "height": region[1]},
                     "patches": len(case.expected["o"]), "mismatches": mismatches,
                     "protocol_violations": len(result.violations),
                     "cycles": result.cycles, "latency_cycles": dut.latency,
                     "idle": 0.2, "backpressure": 0.2, "wall_s": round(sim_s, 2)},
        "extraction_hardware": {
            "block": "FeatureExtractor (line buffers, binarize, distances, sigma threshold)",
            "simulator": simulator, "frames": ["40x24", "20x12"],
            "pixels": len(frame_case.expected["o"]), "mismatches": frame_mismatches,
            "protocol_violations": len(frame_result.violations),
            "cycles": frame_result.cycles, "latency_cycles": extractor.latency,
            "idle": 0.2, "backpressure": 0.2, "wall_s": round(frame_s, 2)},
        "core": core["report"],
    }
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    _plot(out / "report.png", image, dictionary, bits, (top, left, region))
    print(json.dumps(report["hardware"]))
    print(json.dumps(report["extraction_hardware"]))
    print(json.dumps(report["core"]))
    _plot_detections(out / "detections.png", core)
    print(f"wrote {out / 'report.json'}, {out / 'report.png'} and {out / 'detections.png'}")
    clean = not (mismatches or result.violations or frame_mismatches or frame_result.violations
                 or core["report"]["mismatches"])
    return 0 if clean else 1


def _core_run(out, dictionary, simulator, size, fpga):
    """A real frame through the whole core: a face detector's windows."""
    from skimage.transform import resize
    width, height = size
    params = CoreParams(max_width=width, max_height=height, num_classes=2)
    report = {"simulator": simulator, "frame": f"{width}x{height}", "params":
              {"K": params.num_fields, "W": params.patch_size, "J": params.num_classes}}
    model, accuracy = train_face_detector(dictionary, params, window=32)
    if fpga:                     # the FPGA outputs of the full-size core
        start = time.perf_counter()
        full = CoreParams()
        tree = write_core_project(Core(full, dictionary=dictionary), out / "quartus",
                                  dictionary=dictionary, classifier=model).directory
        report["quartus_tree"] = str(tree)
        report["fpga_outputs_s"] = round(time.perf_counter() - start, 1)
    image = bundled_image("astronaut")
    side = max(width, height)
    frame = (resize(image, (side, side), anti_aliasing=True) * 255).astype(np.uint8)
    frame = frame[:height, (side - width) // 2:(side - width) // 2 + width]
    rects = sliding_windows(frame.shape, 32, 4)
    start = time.perf_counter()
    hardware = open_core(simulator, params, check=False)
    hardware.load_dictionary(dictionary)
    hardware.load_classifier(model)
    got = hardware.process([frame], [rects])[0]
    seconds = time.perf_counter() - start
    expected = open_core("model", params)
    expected.load_dictionary(dictionary)
    expected.load_classifier(model)
    want = expected.process([frame], [rects])[0]
    mismatches = int(sum((got.labels != want.labels) | (got.errors != want.errors) |
                         (got.likelihoods != want.likelihoods).any(1) |
                         (got.fvs != want.fvs).any(1)))
    score = got.likelihoods[:, 1] - got.likelihoods[:, 0]
    hits = np.flatnonzero(score > 0)
    keep = [int(hits[k]) for k in non_maximum_suppression(rects[hits], score[hits])][:5]
    stats = hardware.stats                           # None on the model backend
    report.update({"requests": len(rects), "mismatches": mismatches,
                   "cycles": stats and stats.cycles,
                   "avalon_violations": stats and stats.avalon_violations,
                   "detector_training_accuracy": accuracy,
                   "detections": [rects[k].tolist() for k in keep],
                   "wall_s": round(seconds, 1)})
    return {"report": report, "frame": frame, "rects": rects[keep], "scores": score[keep]}


def _plot_detections(path, core):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    fig, ax = plt.subplots(figsize=(5, 4.5), layout="constrained")
    ax.imshow(core["frame"], cmap="gray")
    for (r0, c0, r1, c1), s in zip(core["rects"], core["scores"]):
        ax.add_patch(Rectangle((c0, r0), c1 - c0 + 1, r1 - r0 + 1, fill=False, color="lime"))
        ax.text(c0, r0 - 1, f"{int(s)}", color="lime", fontsize=7)
    r = core["report"]
    ax.set_title(f"face windows from the core ({r['simulator']}): "
                 f"{r['mismatches']} mismatches of {r['requests']}", fontsize=9)
    ax.axis("off")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot(path, image, dictionary, bits, region):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    fields = dictionary.bits()
    fig = plt.figure(figsize=(12, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 8)
    ax = fig.add_subplot(grid[:2, :3])
    ax.imshow(image, cmap="gray")
    top, left, (w, h) = region
    ax.add_patch(Rectangle((left, top), w, h, fill=False, color="red", lw=1.5))
    ax.set_title("input (red: region simulated in hardware)")
    ax.axis("off")
    ax = fig.add_subplot(grid[2, :3])
    tiles = np.ones((2 * 5, 12 * 5)) * 0.5
    for n in range(min(24, len(fields))):
        r, c = divmod(n, 12)
        tiles[r * 5:r * 5 + 4, c * 5:c * 5 + 4] = fields[n]
    ax.imshow(tiles, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    ax.set_title("the 24 most used binary receptive fields")
    ax.axis("off")
    window = (slice(90, 218), slice(150, 278))       # a 128 x 128 crop: head and camera
    for n, k in enumerate([0, 1, 2, 3, 4, 8, 16, 32, 64, 99]):
        ax = fig.add_subplot(grid[n // 5, 3 + n % 5])
        ax.imshow(bits[window + (k,)], cmap="gray", interpolation="nearest")
        ax.set_title(f"PFV bit {k} (crop)", fontsize=9)
        ax.axis("off")
    ax = fig.add_subplot(grid[2, 3:])
    ax.imshow(bits.sum(-1), cmap="viridis")
    ax.set_title("active fields per pixel")
    ax.axis("off")
    fig.savefig(path, dpi=90)
    plt.close(fig)
