"""`make demo`: what the core computes, checked against the golden model, on
the embedded defaults (K = 100, W = 4), in build/demo:

    blocks     the PFV volume of the camera picture; the binarize + distance
               block and the whole feature extractor simulated with random
               stalls on regions of it, against the model (report.png);
    core       the IP core's Verilog and Quartus tree; a face detector
               (train_face_detector: the embedded dictionary, 32 x 32
               windows, the Appendix's four scales) searches her head and
               shoulders in the astronaut picture (CROP), resized by
               IMAGE_SCALE so that her 85-pixel face fits one window at
               scales 1 and 1.2, through the whole emitted core (Verilator by
               default: register loads, video, the detection requests of
               four frames); every answer is compared with the model and the
               top detection with her face's known box (FACE), by IoU
               (detections.png);
    system     the vision system (apps.system) with the bundled face
               detector on the model: a short clip of her face moving over
               grey while a brick patch moves the other way; detections
               start a track, the moving regions are classified (system.png).

The bundled detector (K = 400) does not run on the simulated core here:
Verilator compiles a K = 400 core for tens of minutes on two cores.
report.json holds every figure; the exit status is 1 when a block or the
core differs from the model or the top detection misses her face.
"""

import json
import time

import numpy as np

from ...driver import open_core
from ...flows.quartus import write_core_project
from ...hdl.core import Core
from ...hdl.distance import PatchDistance
from ...hdl.extractor import FeatureExtractor
from ...model import default_dictionary, extract_pfv, unpack_pfv
from ...model.exactness import disagreement
from ...model.images import bundled_image, resize
from ...outputs import check_folder, replacing_path, write_text
from ...params import CoreParams
from ...sim.cases import compare, distance_case, extractor_case, run_case
from ..detect import default_detector, detection_step, detections_of, train_face_detector
from ..system import SystemConfig, VisionSystem, system_params
from ..system.cli import annotate
from ..track import TrackerConfig

# The core's picture: her head and shoulders (top, left, side) in skimage's
# astronaut picture, and her face there (rows, columns, inclusive) as
# scikit-image's LBP cascade finds it (tests/apps/test_detect.py).
CROP = (0, 80, 288)
FACE = np.array([71, 177, 155, 261])
IMAGE_SCALE = 80 / 288          # her 85-pixel face: 24 pixels at scale 1, 28 at 1.2
FACE_IOU = 0.5                  # the top detection's IoU with FACE, at least

# The system's clip: her face (SYSTEM_FACE pixels) and a brick patch on grey.
SYSTEM_SHAPE, SYSTEM_FRAMES, SYSTEM_FACE = (120, 160), 7, 44


def run_demo(out_dir, *, simulator="amaranth", region=(24, 16), core_simulator="verilator",
             fpga=True):

    out = check_folder(out_dir, make=True)                # before the work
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

    core = _core_run(out, dictionary, core_simulator, fpga)
    system = _system_run()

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
            "region": {"top": top - 4, "left": left - 4, "width": 40, "height": 24},
            "pixels": len(frame_case.expected["o"]), "mismatches": frame_mismatches,
            "protocol_violations": len(frame_result.violations),
            "cycles": frame_result.cycles, "latency_cycles": extractor.latency,
            "idle": 0.2, "backpressure": 0.2, "wall_s": round(frame_s, 2)},
        "core": core["report"],
        "system": system["report"],
    }
    write_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    _plot(out / "report.png", image, dictionary, bits, report)
    _plot_detections(out / "detections.png", core)
    _plot_system(out / "system.png", system)
    for key in ("hardware", "extraction_hardware", "core", "system"):
        print(json.dumps(report[key]))
    for line in _checks(report):
        print(line)
    print(f"wrote {out / 'report.json'}, {out / 'report.png'}, {out / 'detections.png'} and "
          f"{out / 'system.png'}")
    clean = not (mismatches or result.violations or frame_mismatches or frame_result.violations
                 or core["report"]["mismatches"] or core["report"]["avalon_violations"]
                 or core["report"]["top_iou"] < FACE_IOU)
    return 0 if clean else 1


def _checks(report):
    """The headline checks, one line each (printed and drawn on report.png)."""
    h, x, c = report["hardware"], report["extraction_hardware"], report["core"]
    cycles = "" if c["cycles"] is None else \
        f", {c['avalon_violations']} Avalon-MM violations, {c['cycles']:,} cycles"
    top = c["detections"][0] if c["detections"] else None
    found = f"top detection {top['box']} margin {top['margin']}" if top else "no detection"
    return [
        f"binarize + distance block ({h['simulator']}): {h['mismatches']} mismatches in "
        f"{h['patches']} patches, {h['protocol_violations']} protocol violations, "
        f"{h['cycles']:,} cycles, latency {h['latency_cycles']} cycles",
        f"feature extractor ({x['simulator']}): {x['mismatches']} mismatches in "
        f"{x['pixels']:,} pixels, {x['protocol_violations']} protocol violations, "
        f"{x['cycles']:,} cycles, latency {x['latency_cycles']} cycles",
        f"whole core ({c['simulator']}): {c['mismatches']} mismatches in {c['requests']} "
        f"detection requests on {len(c['frames'])} frames{cycles}",
        f"face detection: {found}, IoU {c['top_iou']} with her face (at least {FACE_IOU})",
    ]


def _mismatches(got, want):
    """Requests of one frame whose answers differ (label, error, likelihoods, FV)."""
    return int(sum((got.labels != want.labels) | (got.errors != want.errors) |
                   (got.likelihoods != want.likelihoods).any(1) |
                   (got.fvs != want.fvs).any(1)))


def _iou(a, b):
    """Intersection over union of two boxes (r0, c0, r1, c1 inclusive)."""
    rows = min(a[2], b[2]) - max(a[0], b[0]) + 1
    cols = min(a[3], b[3]) - max(a[1], b[1]) + 1
    inter = max(0, rows) * max(0, cols)
    area = (a[2] - a[0] + 1) * (a[3] - a[1] + 1) + (b[2] - b[0] + 1) * (b[3] - b[1] + 1)
    return float(inter / (area - inter))


def _core_run(out, dictionary, simulator, fpga):
    """The face detector's search of CROP through the whole core, against the model."""
    detector, training = train_face_detector(dictionary, CoreParams(num_classes=2))
    report = {"simulator": simulator}
    if fpga:                     # the FPGA outputs of the full-size core
        start = time.perf_counter()
        full = CoreParams()
        tree = write_core_project(Core(full, dictionary=dictionary), out / "quartus",
                                  dictionary=dictionary, classifier=detector.classifier)
        report["quartus_tree"] = str(tree.directory)
        report["fpga_outputs_s"] = round(time.perf_counter() - start, 1)
    top, left, side = CROP
    picture = bundled_image("astronaut")[top:top + side, left:left + side]
    step = detection_step(detector, picture, image_scale=IMAGE_SCALE)
    rows, cols = (max(f.shape[n] for f in step.frames) for n in (0, 1))
    params = detector.core_params(base=CoreParams(max_width=cols, max_height=rows,
                                                  num_classes=2))
    start = time.perf_counter()
    hardware = detector.open(simulator, params)
    got = hardware.process(step.frames, step.requests)
    seconds = time.perf_counter() - start
    want = detector.open("model", params).process(step.frames, step.requests)
    found = detections_of(detector, step, got)
    boxes = found.boxes + [top, left, top, left]            # in the astronaut picture
    stats = hardware.stats                                  # None on the model backend
    report.update({
        "params": {"K": params.num_fields, "W": params.patch_size, "J": params.num_classes,
                   "max_width": params.max_width, "max_height": params.max_height},
        "picture": {"image": "astronaut", "top": top, "left": left, "side": side,
                    "image_scale": round(IMAGE_SCALE, 4)},
        "frames": [f"{f.shape[1]}x{f.shape[0]}" for f in step.frames],
        "requests": sum(len(r) for r in step.requests),
        "mismatches": sum(_mismatches(g, w) for g, w in zip(got, want)),
        "cycles": stats and stats.cycles,
        "avalon_violations": stats and stats.avalon_violations,
        "detector": {"window": detector.window, "scales": list(detector.scales),
                     "step": detector.step, "threshold": detector.threshold, **training},
        "detections": [{"box": b.tolist(), "margin": round(float(s), 3), "scale": float(k)}
                       for b, s, k in zip(boxes, found.scores, found.scales)],
        "face": FACE.tolist(),
        "top_iou": round(_iou(boxes[0], FACE), 3) if len(found) else 0.0,
        "wall_s": round(seconds, 1)})
    return {"report": report, "picture": picture, "origin": (top, left), "boxes": boxes,
            "scores": found.scores}


def _system_clip():
    """Her face moving right and down over grey, a brick patch moving left:
    the frames and the face's true boxes (x, y, w, h)."""
    n = SYSTEM_FACE
    face = resize(bundled_image("astronaut")[FACE[0]:FACE[2] + 1, FACE[1]:FACE[3] + 1], (n, n))
    brick = resize(bundled_image("brick")[100:228, 100:228], (32, 32))
    frames, truth = [], []
    for f in range(SYSTEM_FRAMES):
        frame = np.full(SYSTEM_SHAPE, 120, np.uint8)
        y, x = 30 + 2 * f, 40 + 3 * f
        frame[y:y + n, x:x + n] = face
        frame[88:120, 124 - 4 * f:156 - 4 * f] = brick
        frames.append(frame)
        truth.append((x, y, n, n))
    return frames, truth


def _system_run():
    """The vision system on _system_clip with the bundled detector, on the model."""
    detector = default_detector()
    config = SystemConfig(max_targets=2, tracker=TrackerConfig(hypotheses=1))
    frames, truth = _system_clip()
    start = time.perf_counter()
    core = open_core("model", system_params(detector, SYSTEM_SHAPE, config))
    system = VisionSystem(core, detector, config)
    reports = [system.step(frame) for frame in frames]
    seconds = time.perf_counter() - start
    last, (x, y, w, h) = reports[-1], truth[-1]
    errors = [float(np.hypot(tx + tw / 2 - x - w / 2, ty + th / 2 - y - h / 2))
              for _, tx, ty, tw, th, lost in last.tracks if not lost]
    report = {
        "backend": "model", "detector": f"bundled (K = {detector.num_fields})",
        "frames": len(frames), "shape": list(SYSTEM_SHAPE), "hypotheses": 1,
        "detections": [len(r.detections) for r in reports],
        "moving_regions": [len(r.regions) for r in reports],
        "moving_faces": [int(r.labels.sum()) for r in reports],
        "tracks_started": [[r.index, i] for r in reports for i in r.started],
        "face": list(truth[-1]),
        "last_frame": last.to_json(),
        "track_centre_error_px": round(min(errors), 1) if errors else None,
        "wall_s": round(seconds, 2)}
    return {"report": report, "frame": frames[-1], "last": last, "truth": truth[-1]}


def _plot_detections(path, core):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    r = core["report"]
    top, left = core["origin"]
    fig, ax = plt.subplots(figsize=(5.6, 6.4), layout="constrained")
    ax.imshow(core["picture"], cmap="gray", vmin=0, vmax=255)
    r0, c0, r1, c1 = FACE - [top, left, top, left]
    ax.add_patch(Rectangle((c0 - 0.5, r0 - 0.5), c1 - c0 + 1, r1 - r0 + 1, fill=False,
                           color="yellow", ls="--", lw=1.5, label="her face (known position)"))
    for n, ((r0, c0, r1, c1), s) in enumerate(zip(core["boxes"] - [top, left, top, left],
                                                  core["scores"])):
        ax.add_patch(Rectangle((c0 - 0.5, r0 - 0.5), c1 - c0 + 1, r1 - r0 + 1, fill=False,
                               color="lime" if n == 0 else "orange", lw=2.5 if n == 0 else 1,
                               label="top detection" if n == 0 else
                               "other detections" if n == 1 else None))
        ax.text(c0, r1 + 4, f"margin {s:.2f}", color="lime" if n == 0 else "orange",
                fontsize=8, va="top", bbox={"facecolor": "black", "alpha": 0.6, "lw": 0})
    ax.legend(loc="lower right", fontsize=8, framealpha=0.8)
    verdict = "finds her face" if r["top_iou"] >= FACE_IOU else "misses her face"
    ax.set_title(f"the core ({r['simulator']}) {verdict}: top detection IoU {r['top_iou']}\n"
                 f"{r['mismatches']} mismatches with the model in {r['requests']} window "
                 f"requests", fontsize=9)
    scales = ", ".join(map(str, r["detector"]["scales"]))
    fig.supxlabel(f"face detector K = {r['params']['K']}: 32 x 32 windows every 8 pixels of "
                  f"{len(r['frames'])} frames,\n{', '.join(r['frames'])} (the picture x "
                  f"{IMAGE_SCALE:.3f} x the scales {scales});\nthe astronaut picture's rows "
                  f"{top}..{top + CROP[2] - 1}, columns {left}..{left + CROP[2] - 1}",
                  fontsize=8)
    ax.axis("off")
    with replacing_path(path) as temp:
        fig.savefig(temp, dpi=100, bbox_inches="tight", format="png")
    plt.close(fig)


def _plot_system(path, system):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    r, last = system["report"], system["last"]
    fig, ax = plt.subplots(figsize=(6.4, 5.6), layout="constrained")
    ax.imshow(annotate(system["frame"], last), interpolation="nearest")
    x, y, w, h = system["truth"]
    ax.add_patch(Rectangle((x - 0.5, y - 0.5), w, h, fill=False, color="cyan", ls="--", lw=1))
    started = ", ".join(f"track {i} on frame {f}" for f, i in r["tracks_started"]) or "none"
    started += " (from 0)" if r["tracks_started"] else ""
    ax.set_title(f"the vision system ({r['backend']}), the last of {r['frames']} frames: "
                 f"detection,\ntracking and moving regions in one core call per frame",
                 fontsize=9)
    fig.supxlabel(f"white: detections (the bundled detector, K = 400); thick, coloured: "
                  f"tracks ({started},\nfrom detections); orange / grey: moving regions the "
                  f"core scores as face / not face; dashed cyan: her face", fontsize=8)
    ax.axis("off")
    with replacing_path(path) as temp:
        fig.savefig(temp, dpi=100, bbox_inches="tight", format="png")
    plt.close(fig)


def _plot(path, image, dictionary, bits, report):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    fields, k = dictionary.bits(), dictionary.num_fields
    crop = (90, 150, 128)                            # the bit maps' crop: head and camera
    fig = plt.figure(figsize=(15, 6.2), layout="constrained")
    upper, lower = fig.subfigures(2, 1, height_ratios=[4.4, 1.5])
    panels = upper.subfigures(1, 3, width_ratios=[3.2, 6, 3.8])
    ax = panels[0].subplots()
    ax.imshow(image, cmap="gray")
    h, x = report["hardware"]["region"], report["extraction_hardware"]["region"]
    for (t, l, w, hh), colour, label in [
            ((crop[0], crop[1], crop[2], crop[2]), "white", "crop of the PFV bit maps"),
            ((x["top"], x["left"], x["width"], x["height"]), "yellow",
             "40 x 24, 20 x 12 frames: feature extractor"),
            ((h["top"], h["left"], h["width"], h["height"]), "red",
             "24 x 16 region: binarize + distance block")]:
        ax.add_patch(Rectangle((l, t), w, hh, fill=False, color=colour, lw=1.2, label=label))
    ax.legend(loc="lower left", fontsize=7, framealpha=0.8)
    ax.set_title(f"input: the camera picture ({image.shape[1]} x {image.shape[0]}) and the "
                 f"regions\nsimulated in hardware ({report['hardware']['simulator']})",
                 fontsize=9)
    ax.axis("off")
    panels[1].suptitle(f"PFV bit maps: white where receptive field n is active (of K = {k}), "
                       f"in the {crop[2]} x {crop[2]} crop", fontsize=10)
    window = (slice(crop[0], crop[0] + crop[2]), slice(crop[1], crop[1] + crop[2]))
    axes = panels[1].subplots(2, 5)
    for ax, n in zip(axes.flat, [0, 1, 2, 3, 4, 8, 16, 32, 64, 99]):
        ax.imshow(bits[window + (n,)], cmap="gray", interpolation="nearest")
        ax.set_title(f"field {n}", fontsize=9)
        ax.axis("off")
    ax = panels[2].subplots()
    density = ax.imshow(bits.sum(-1), cmap="viridis")
    panels[2].colorbar(density, ax=ax, shrink=0.7, label="active fields")
    e = report["extraction"]
    ax.set_title(f"active-field density: fields active per pixel\n(mean "
                 f"{e['active_per_pixel_mean']} of {k}: the PFV is sparse)", fontsize=9)
    ax.axis("off")
    left, right = lower.subfigures(1, 2, width_ratios=[4, 8])
    ax = left.subplots()
    tiles = np.ones((2 * 5, 12 * 5)) * 0.5
    for n in range(min(24, len(fields))):
        r, c = divmod(n, 12)
        tiles[r * 5:r * 5 + 4, c * 5:c * 5 + 4] = fields[n]
    ax.imshow(tiles, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    ax.set_title(f"receptive fields: the 24 most used of {k}, {dictionary.patch_size} x "
                 f"{dictionary.patch_size} binary patterns", fontsize=9)
    ax.axis("off")
    ax = right.subplots()
    ax.axis("off")
    ax.text(0, 1, "checks against the golden model, every answer compared:", va="top",
            ha="left", fontsize=10, weight="bold")
    ax.text(0, 0.8, "\n".join(_checks(report)), va="top", ha="left", fontsize=9.5)
    with replacing_path(path) as temp:
        fig.savefig(temp, dpi=90, format="png")
    plt.close(fig)
