"""`brfcore bench detect`: face detection on real video frames, ours beside a peer.

The test frames are those of the face sequences of the MILTrack data
(../shared/data/README.md: `david`, `faceocc`), the annotated rows of their
ground truth only (every 5th row; rows 0,0,0,0 are skipped), one true face
per frame. Both detectors search the same range of face sizes, window /
(image_scale * s) pixels for the scales s of the detector (default: 32 /
(0.5 * 1.2) = 53 to 32 / (0.5 * 0.6) = 107 pixels; the faces of these two
sequences are 75 x 97 and 116 x 146 boxes, heads with hair):

    brfcore   model.detect.detect through the host driver (default backend
              "model"): the frame resized to each scale, 32 x 32 windows
              every 8 pixels, the core's likelihoods, non-maximum suppression;
              a detection's score is its margin; the PR curve sweeps it.
    cascade   scikit-image's LBP frontal-face cascade
              (skimage.feature.Cascade(lbp_frontal_face_cascade_filename()),
              detect_multi_scale, scale_factor 1.2, step_ratio 1, the same
              size range). It gives no score: it is run with
              min_neighbor_number = 1, 2, 3, 4, 6, 8, 12, 16, and a box scores
              the largest number it survives; its operating point is
              scikit-image's default, 4. Its frames per second are those of
              the run with 4 (one of the eight).

Scoring is the paper's conservative criterion (model.detect.precision_recall):
a detection is correct if its centre falls inside the true box; a face is
found if its centre falls inside a detection. "precision" and "recall" are at
the operating point (ours: margin >= the detector's threshold), "ap" is the
average precision over the whole curve, sum (R_i - R_{i-1}) P_i.
"""

import json
import time
from pathlib import Path

import numpy as np

from ...outputs import check_output, replacing_path
from ..media import load_sequence
from .detector import Detector, default_detector, detect, scale_plan
from .metrics import precision_recall

__all__ = ["SEQUENCES", "read_sequence", "run", "run_from_args",
           "cascade_detections", "NEIGHBOURS"]

SEQUENCES = ("david", "faceocc")
NEIGHBOURS = (1, 2, 3, 4, 6, 8, 12, 16)
DEFAULT_NEIGHBOURS = 4
DEFAULT_IMAGE_SCALE = 0.5


def read_sequence(folder, name):
    """[(frame number, uint8 image, true box (1, 4) inclusive r0, c0, r1, c1)]
    of the annotated ground-truth rows of sequence `name` in MILTrack layout,
    as the tracking benchmark reads it (bench_track.load_sequence)."""
    root = Path(folder) / name
    frames_file, gt_file = root / f"{name}_frames.txt", root / f"{name}_gt.txt"
    for path in (frames_file, gt_file, root / "imgs"):
        if not path.exists():
            raise FileNotFoundError(f"{path} not found: --data must name a folder of "
                                    f"sequences in the MILTrack layout (S/S_frames.txt, "
                                    f"S/S_gt.txt, S/imgs/imgNNNNN.png; see "
                                    f"../shared/data/README.md)")
    try:
        first = int(frames_file.read_text().split(",")[0])
        seq = load_sequence(root)
    except ValueError as e:
        raise ValueError(f"{root}: not MILTrack ground truth ({e})") from None
    out = [(first + i, frame, np.array([[y, x, y + h - 1, x + w - 1]]))
           for i, (frame, (x, y, w, h)) in enumerate(zip(seq["frames"], seq["gt"]))
           if not x == y == w == h == 0]
    if not out:
        raise ValueError(f"{gt_file} has no annotated row")
    return out


def _cascade():
    from skimage.data import lbp_frontal_face_cascade_filename
    from skimage.feature import Cascade
    return Cascade(lbp_frontal_face_cascade_filename())


def cascade_detections(cascade, image, min_size, max_size, neighbours=NEIGHBOURS,
                       timed=DEFAULT_NEIGHBOURS):
    """(boxes (N, 4) inclusive corners, scores (N,), seconds): the cascade's
    boxes over the runs with each min_neighbor_number, scored by the largest
    it survives; seconds, what the run with min_neighbor_number = `timed`
    (the operating point) took."""
    best, seconds = {}, 0.0
    for m in neighbours:
        t = time.perf_counter()
        found = cascade.detect_multi_scale(image, scale_factor=1.2, step_ratio=1,
                                           min_size=(min_size, min_size),
                                           max_size=(max_size, max_size),
                                           min_neighbor_number=m)
        if m == timed:
            seconds = time.perf_counter() - t
        for d in found:
            key = (d["r"], d["c"], d["r"] + d["height"] - 1, d["c"] + d["width"] - 1)
            best[key] = max(best.get(key, 0), m)
    boxes = np.array(list(best), np.int64).reshape(-1, 4)
    return boxes, np.array(list(best.values()), float), seconds


def _point(curve, threshold):
    """(precision, recall) of the detections scoring >= threshold."""
    t = curve["thresholds"]
    n = np.flatnonzero(t >= threshold)
    if not len(n):
        return 1.0, 0.0
    return float(curve["precision"][n[-1]]), float(curve["recall"][n[-1]])


def _summary(per_image, threshold, seconds, frames):
    curve = precision_recall(per_image)
    p, r = _point(curve, threshold)
    kept = sum(int((np.asarray(s) >= threshold).sum()) for _, s, _ in per_image)
    return {"precision": round(p, 4), "recall": round(r, 4),
            "ap": round(curve["average_precision"], 4),
            "fps": round(frames / seconds, 2) if seconds > 0 else None,
            "frames": frames, "objects": curve["objects"], "detections": kept}, curve


def run(data_dir, *, detector=None, sequences=SEQUENCES, backend="model",
        image_scale=DEFAULT_IMAGE_SCALE, mode="frames", limit=None, peer=True,
        plot="build/bench/detect_pr.png", verbose=False):
    """The benchmark; returns the JSON document (see the module docstring):
    {"sequences": {name: {"brfcore": {...}, "cascade": {...}}}, "overall":
    {...}, "settings": {...}, "seconds"}; writes the PR curves to `plot`."""
    import sys
    from threadpoolctl import threadpool_limits
    if plot:
        check_output(plot, suffixes=(".png",), new_folder=True)      # before the work
    detector = default_detector() if detector is None else detector
    start = time.perf_counter()
    small = int(np.floor(detector.window / (image_scale * max(detector.scales))))
    large = int(np.ceil(detector.window / (image_scale * min(detector.scales))))
    doc = {"sequences": {}, "overall": {}, "settings": {
        "backend": backend, "mode": mode, "image_scale": image_scale,
        "window": detector.window, "scales": list(detector.scales), "step": detector.step,
        "threshold": detector.threshold, "overlap": detector.overlap,
        "face_sizes": [small, large], "num_fields": detector.num_fields,
        "cascade": {"scale_factor": 1.2, "step_ratio": 1, "min_size": small,
                    "max_size": large, "min_neighbor_number": list(NEIGHBOURS),
                    "operating_point": DEFAULT_NEIGHBOURS},
        "criterion": "a detection is correct if its centre falls inside the true box; a "
                     "face is found if its centre falls inside a detection"}}
    ours_all, peer_all, curves = [], [], {}
    totals = {"brfcore": [0.0, 0], "cascade": [0.0, 0]}
    cascade = _cascade() if peer else None
    data = {name: read_sequence(data_dir, name)[:limit] for name in sequences}
    shapes = {fs for items in data.values() for _, im, _ in items
              for fs in scale_plan(im.shape, detector, image_scale=image_scale,
                                   mode=mode).frames}
    core = detector.open(backend, detector.core_params(sorted(shapes)))
    with threadpool_limits(1):
        for name, items in data.items():
            ours, theirs = [], []
            t_ours = t_peer = 0.0
            for _, image, truth in items:
                t = time.perf_counter()
                found = detect(core, detector, image, image_scale=image_scale, mode=mode,
                               threshold=-np.inf)
                t_ours += time.perf_counter() - t
                ours.append((found.boxes, found.scores, truth))
                if peer:
                    boxes, scores, seconds = cascade_detections(cascade, image, small, large)
                    t_peer += seconds
                    theirs.append((boxes, scores, truth))
            row = {}
            row["brfcore"], curves[(name, "brfcore")] = _summary(
                ours, detector.threshold, t_ours, len(items))
            totals["brfcore"][0] += t_ours
            totals["brfcore"][1] += len(items)
            ours_all += ours
            if peer:
                row["cascade"], curves[(name, "cascade")] = _summary(
                    theirs, DEFAULT_NEIGHBOURS, t_peer, len(items))
                totals["cascade"][0] += t_peer
                totals["cascade"][1] += len(items)
                peer_all += theirs
            doc["sequences"][name] = row
            if verbose:
                print(f"{name}: {json.dumps(row)}", file=sys.stderr, flush=True)
    doc["overall"]["brfcore"], curves[("overall", "brfcore")] = _summary(
        ours_all, detector.threshold, *totals["brfcore"])
    if peer:
        doc["overall"]["cascade"], curves[("overall", "cascade")] = _summary(
            peer_all, DEFAULT_NEIGHBOURS, *totals["cascade"])
    doc["seconds"] = round(time.perf_counter() - start, 1)
    if plot:
        plot_curves(curves, doc, plot)
        doc["plot"] = str(plot)
    return doc


def plot_curves(curves, doc, path):
    """Precision against recall, one panel per sequence and one overall."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(doc["sequences"]) + ["overall"]
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.8), squeeze=False)
    labels = {"brfcore": "brfcore (binary RF, core)", "cascade": "skimage LBP cascade"}
    for ax, name in zip(axes[0], names):
        row = doc["overall"] if name == "overall" else doc["sequences"][name]
        for who, colour in (("brfcore", "C0"), ("cascade", "C1")):
            if (name, who) not in curves:
                continue
            c = curves[(name, who)]
            ax.plot(np.r_[0, c["recall"]], np.r_[1, c["precision"]], color=colour,
                    drawstyle="steps-post",
                    label=f"{labels[who]}, AP {row[who]['ap']:.2f}")
            ax.plot(row[who]["recall"], row[who]["precision"], "o", color=colour)
        ax.set_xlim(0, 1.02)
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_title(f"{name} ({row['brfcore']['frames']} frames)")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower left", fontsize=7)
    fig.suptitle("faces, centre criterion (dots: operating points)", fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with replacing_path(path) as temp:
        fig.savefig(temp, dpi=110, format="png")
    plt.close(fig)


def run_from_args(args):
    data = getattr(args, "data", None)
    if data is None:
        raise ValueError("bench detect needs --data DIR: a folder of MILTrack-layout "
                         "sequences (e.g. ../shared/data/tracking)")
    path = getattr(args, "detector", None)
    return run(data, detector=Detector.load(path) if path else None,
               sequences=getattr(args, "sequences", None) or SEQUENCES,
               backend=getattr(args, "backend", "model"),
               image_scale=getattr(args, "image_scale", None) or DEFAULT_IMAGE_SCALE,
               mode=getattr(args, "mode", "frames"), limit=getattr(args, "limit", None),
               peer=not getattr(args, "no_peer", False),
               plot=getattr(args, "plot", "build/bench/detect_pr.png"), verbose=True)
