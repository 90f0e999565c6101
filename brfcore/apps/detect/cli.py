"""The detection commands of `brfcore`: detect, train-detector and bench
detect; hooks for brfcore.cli.

The detector, its training and the benchmark are imported when a command runs
(lazy imports: they keep `brfcore --help` fast)."""

import json

from ...arguments import BACKENDS, add_bench, add_sequences, at_least, dictionary, positive
from ...model.images import load_image
from ...outputs import check_output, replacing_path
from ...params import CoreParams

__all__ = ["add_commands", "add_benches", "cmd_detect", "cmd_train_detector",
           "draw_detections"]


def _detector(path):
    from .detector import Detector, default_detector
    return Detector.load(path) if path else default_detector()


def cmd_detect(args):
    from .detector import check_memory, detect, scale_plan
    if args.out:
        check_output(args.out, suffixes=(".png",))
    detector = _detector(args.detector)
    image = load_image(args.image)
    shapes = scale_plan(image.shape, detector, image_scale=args.image_scale,
                        mode=args.mode).frames
    check_memory(detector, shapes, what=args.image, image_scale=args.image_scale)
    core = detector.open(args.backend, detector.core_params(shapes))
    found = detect(core, detector, image, image_scale=args.image_scale, mode=args.mode,
                   threshold=args.threshold)
    boxes = [{"r0": int(b[0]), "c0": int(b[1]), "r1": int(b[2]), "c1": int(b[3]),
              "score": round(float(s), 4), "scale": float(k)}
             for b, s, k in zip(found.boxes, found.scores, found.scales)]
    if args.out:
        draw_detections(args.out, image, found)
    if args.json:
        print(json.dumps({"image": args.image, "shape": list(image.shape),
                          "backend": args.backend, "detections": boxes,
                          **({"out": args.out} if args.out else {})}))
    else:
        print(f"{len(boxes)} detections in {args.image} ({image.shape[1]}x{image.shape[0]}), "
              f"r0 c0 r1 c1 score:")
        for b in boxes:
            print(f"  {b['r0']} {b['c0']} {b['r1']} {b['c1']} {b['score']:.3f}")
        if args.out:
            print(f"wrote {args.out}")
    return 0


def draw_detections(path, image, found, truths=()):
    """An annotated PNG: the detections in green with their margins, the
    true boxes (if any) in red; written through a temporary name."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    h, w = image.shape
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.imshow(image, cmap="gray", vmin=0, vmax=255)
    for r0, c0, r1, c1 in truths:
        ax.add_patch(Rectangle((c0 - 0.5, r0 - 0.5), c1 - c0 + 1, r1 - r0 + 1, fill=False,
                               color="red", lw=1.5))
    for (r0, c0, r1, c1), s in zip(found.boxes, found.scores):
        ax.add_patch(Rectangle((c0 - 0.5, r0 - 0.5), c1 - c0 + 1, r1 - r0 + 1, fill=False,
                               color="lime", lw=1.5))
        ax.text(c0, r0 - 2, f"{s:.2f}", color="lime", fontsize=7)
    ax.axis("off")
    with replacing_path(path) as temp:
        fig.savefig(temp, dpi=100, format="png")
    plt.close(fig)


def cmd_train_detector(args):
    from ...model import learn_dictionary
    from .training import train_detector
    check_output(args.output)
    params = CoreParams(num_fields=args.fields, num_classes=2)
    if args.dictionary or args.fields == 100:
        fields = dictionary(args.dictionary, params)
    else:                           # K fields learned as `brfcore learn` does, seeded
        print(f"learning a dictionary of K = {args.fields} fields", flush=True)
        fields = learn_dictionary(params, seed=args.seed)
    detector, report = train_detector(
        fields, params, copies=args.copies, crops=args.crops, noise=args.noise,
        hard_rounds=args.hard_rounds, hard_per_image=args.hard_per_image, c=args.c,
        threshold=args.threshold, seed=args.seed, verbose=lambda msg: print(msg, flush=True))
    detector.save(args.output)
    print(f"wrote {args.output}: {report['positives']} faces, {report['negatives']} + "
          f"{sum(report['hard_negatives'])} hard non-faces, training accuracy "
          f"{report['accuracy_quantized']:.4f} (quantized), {report['seconds']} s")
    return 0


def add_commands(sub):
    """Add `detect` and `train-detector` to the `brfcore` subparsers."""
    p = sub.add_parser("detect", help="multi-scale face (object) detection on an image")
    p.add_argument("image", help="an image file or a bundled image name (astronaut, ...)")
    p.add_argument("--detector", help="a detector file from train-detector "
                                      "(default: the bundled face detector)")
    p.add_argument("--backend", choices=BACKENDS, default="model",
                   help="the core: the golden model or a simulator")
    p.add_argument("--image-scale", type=positive, default=1.0,
                   help="resize the image by this first: the detector finds objects of "
                        "window / (image-scale * s) pixels for its scales s")
    p.add_argument("--mode", choices=["frames", "windows"], default="frames",
                   help="one resized frame per scale (the paper's), or scaled windows on "
                        "one frame")
    p.add_argument("--threshold", type=float, default=None,
                   help="margin of a detection (default: the detector's)")
    p.add_argument("--out", help="write the annotated image (PNG) here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=cmd_detect)

    p = sub.add_parser("train-detector",
                       help="train a face detector on the LFW subset (augmented) to a file")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--dictionary", help="dictionary JSON (default: the embedded one for "
                                        "K = 100, else one learned with --seed)")
    p.add_argument("--fields", type=int, default=400, help="K of the dictionary")
    p.add_argument("--copies", type=at_least(0), default=40,
                   help="augmented copies of each face")
    p.add_argument("--crops", type=at_least(0), default=4000, help="random face-free crops")
    p.add_argument("--noise", type=float, default=4.0,
                   help="Gaussian noise (grey levels, up to) on the augmented faces, the LFW "
                        "non-faces and the random crops")
    p.add_argument("--hard-rounds", type=at_least(0), default=3,
                   help="hard-negative mining rounds")
    p.add_argument("--hard-per-image", type=at_least(0), default=150,
                   help="hard negatives per face-free image and round, at most")
    p.add_argument("--c", type=float, default=0.1, help="the SVM's C")
    p.add_argument("--threshold", type=float, default=0.0, help="the detection margin")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=cmd_train_detector)


def _bench_detect(args):
    from .bench import run_from_args
    return run_from_args(args)


def add_benches(benches):
    p = add_bench(benches, "detect", "face detection on annotated sequences, ours and the "
                  "LBP cascade", _bench_detect)
    add_sequences(p, "the face sequences")
    p.add_argument("--detector", help="detect: a detector file (default: the bundled one)")
    p.add_argument("--image-scale", type=float, default=None,
                   help="detect: resize factor applied before the scale space (default: "
                        "apps.detect.bench.DEFAULT_IMAGE_SCALE, 0.5)")
    p.add_argument("--mode", choices=["frames", "windows"], default="frames",
                   help="detect: one resized frame per scale, or scaled windows on one frame")
    p.add_argument("--limit", type=at_least(1), default=None,
                   help="detect: first N annotated frames of each sequence")
    p.add_argument("--no-peer", action="store_true", help="detect: skip the cascade")
    p.add_argument("--plot", default="build/bench/detect_pr.png",
                   help="detect: where the PR curve PNG goes")
