"""`brfcore bench system`: the vision system on real sequences, every function at once.

Each sequence of the MILTrack layout (../shared/data/README.md) runs through
VisionSystem from its first frame, with no box given: detection on every
frame (the bundled face detector unless --detector), tracks started from
its detections, moving regions found and classified (--no-motion: none).

    detection  precision and recall at the detector's threshold on the
               annotated frames (the paper's centre criterion, as bench
               detect), "ap" over the detections kept (the curve stops at the
               threshold: bench detect sweeps the whole of it)
    tracking   on each annotated frame the track nearest the true centre (an
               oracle association, as multi-object scores match tracks to the
               truth); "precision20" the share of annotated frames with such a
               track within 20 pixels (a frame without a track is a miss),
               "cle" its mean centre error where there is one, "tracks_started"
               and "id_switches" (frames on which the nearest track's id is not
               the last one's). bench tracking starts from the true box: its
               figures are the ones to compare with
    motion     regions found, those classified as the detector's object, and
               of those the ones holding the true centre
    budget     the core cycles of each frame's call (budget.call_cycles: by
               function and stage; the bottleneck stage is the frame's), on
               every `budget_every`-th frame: "total" the mean of the frames'
               cycles, a function's the mean of its slowest stage, "by_stage"
               each stage's mean; and the clock 50 Hz needs at "total"
    host       milliseconds a frame by function, the core call apart (the
               model backend computes the core's work in software)

"headline_load": the paper's 20 targets + detection + 10 moving regions on a
640 x 512 frame (budget.headline_call), its cycles and clock; its host
milliseconds per target are the sequences' tracking milliseconds per track.
"""

import sys
import time

import numpy as np

from ...driver import open_core
from ..detect.detector import Detector, default_detector
from ..detect.metrics import precision_recall
from ..media import find_sequences, load_sequence
from ..track.tracker import box_centres
from .budget import HEADLINE, call_cycles, headline_call
from .system import SystemConfig, VisionSystem, system_params

__all__ = ["DEFAULT_IMAGE_SCALE", "run", "run_from_args", "run_sequence", "score_tracks"]

DEFAULT_IMAGE_SCALE = 0.5           # bench detect's: faces of 53 to 107 pixels


def score_tracks(reports, gt):
    """{"precision20", "cle", "tracks_started", "id_switches"} of FrameReports
    against the true boxes gt (F, 4) x, y, w, h (rows of zeros: not annotated)."""
    errors, last, switches = [], None, 0
    for report, truth in zip(reports, gt):
        if not truth.any():
            continue
        if not report.tracks:
            errors.append(np.inf)
            continue
        boxes = np.array([t[1:5] for t in report.tracks], np.float64)
        err = np.hypot(*(box_centres(boxes) - box_centres(truth)).T)
        best = int(np.argmin(err))
        track_id = report.tracks[best][0]
        switches += last is not None and track_id != last
        last = track_id
        errors.append(float(err[best]))
    errors = np.array(errors)
    found = np.isfinite(errors)
    return {"precision20": round(float((errors <= 20).mean()), 4) if len(errors) else None,
            "cle": round(float(errors[found].mean()), 3) if found.any() else None,
            "tracks_started": int(sum(len(r.started) for r in reports)),
            "id_switches": int(switches)}


def _detection_scores(reports, gt, threshold):
    per_image = []
    for report, (x, y, w, h) in zip(reports, gt):
        if w == 0 and h == 0:
            continue
        truth = np.array([[y, x, y + h - 1, x + w - 1]])
        per_image.append((report.detections.boxes, report.detections.scores, truth))
    curve = precision_recall(per_image)
    kept = curve["thresholds"] >= threshold
    p = float(curve["precision"][kept][-1]) if kept.any() else 1.0
    r = float(curve["recall"][kept][-1]) if kept.any() else 0.0
    return {"precision": round(p, 4), "recall": round(r, 4),
            "ap": round(curve["average_precision"], 4), "frames": len(per_image)}


def _motion_scores(reports, gt):
    regions = target = on_truth = 0
    for report, truth in zip(reports, gt):
        regions += len(report.regions)
        target += int(report.labels.sum())
        if truth.any():
            cx, cy = box_centres(truth)
            for (x, y, w, h), label in zip(report.regions, report.labels):
                on_truth += int(bool(label) and x <= cx < x + w and y <= cy < y + h)
    return {"regions": regions, "classified_as_target": target,
            "target_on_truth": on_truth}


def _budget(params, reports, every):
    sampled = [call_cycles(params, r.call) for r in reports[::every]]
    functions = sampled[0]["by_function"]
    mean = {name: int(np.mean([max(s["by_function"][name].values()) for s in sampled]))
            for name in functions}
    by_stage = {stage: int(np.mean([s["by_stage"][stage] for s in sampled]))
                for stage in sampled[0]["by_stage"]}
    total = int(np.mean([s["cycles"] for s in sampled]))
    return {"total": total, **mean, "by_stage": by_stage, "frames_sampled": len(sampled)}, \
        round(total * 50 / 1e6, 1)


def run_sequence(folder, detector, config, *, backend="model", max_frames=None,
                 budget_every=10, log=None):
    """One sequence's row of the benchmark (see the module docstring)."""
    seq = load_sequence(folder, max_frames)
    frames, gt = seq["frames"], seq["gt"]
    params = system_params(detector, frames[0].shape, config)
    system = VisionSystem(open_core(backend, params), detector, config)
    reports, start = [], time.perf_counter()
    for frame in frames:
        reports.append(system.step(frame))
    seconds = time.perf_counter() - start
    budget, mhz = _budget(params, reports, budget_every)
    host = {k: round(float(np.mean([r.ms.get(k, 0.0) for r in reports])), 2)
            for k in ("detection", "tracking", "motion", "scheduling", "core")}
    tracks = np.mean([len(r.tracks) for r in reports])
    row = {"frames": len(frames), "shape": list(frames[0].shape),
           "detection": _detection_scores(reports, gt, detector.threshold),
           "tracking": score_tracks(reports, gt),
           "motion": _motion_scores(reports, gt),
           "core_cycles_per_frame": budget, "core_mhz_for_50hz": mhz,
           "host_ms_per_frame": host,
           "host_ms_per_track": round(host["tracking"] / tracks, 2) if tracks else None,
           "mean_tracks": round(float(tracks), 2),
           "fps": round(len(frames) / seconds, 2)}
    if log:
        print(f"bench system: {seq['name']}: {row['tracking']}, detection "
              f"{row['detection']}, {mhz} MHz for 50 Hz", file=log, flush=True)
    return row


def run(data, *, sequences=None, detector=None, backend="model", max_frames=None,
        image_scale=DEFAULT_IMAGE_SCALE, motion=True, budget_every=10, headline=HEADLINE,
        log=sys.stderr):
    """The benchmark's JSON document (see the module docstring); `headline`:
    the load of "headline_load" (budget.HEADLINE: the paper's)."""
    from threadpoolctl import threadpool_limits
    detector = default_detector() if detector is None else detector
    config = SystemConfig(motion=motion, image_scale=image_scale)
    folders = {f.name: f for f in find_sequences(data)}
    names = list(folders) if not sequences else list(sequences)
    missing = [s for s in names if s not in folders]
    if missing:
        raise ValueError(f"no sequence {missing} in {data}: found {sorted(folders)}")
    doc = {"sequences": {}, "settings": {
        "backend": backend, "image_scale": image_scale, "motion": motion,
        "max_targets": config.max_targets, "hypotheses": config.tracker.hypotheses,
        "confirm": config.confirm, "end_after": config.end_after,
        "budget": "cycle models, the slowest stage of each call (budget.call_cycles)"}}
    start = time.perf_counter()
    with threadpool_limits(1):
        for name in names:
            doc["sequences"][name] = run_sequence(folders[name], detector, config,
                                                  backend=backend, max_frames=max_frames,
                                                  budget_every=budget_every, log=log)
        params, call = headline_call(detector, config, **headline)
    head = call_cycles(params, call)
    per_track = [row["host_ms_per_track"] for row in doc["sequences"].values()
                 if row["host_ms_per_track"] is not None]
    doc["headline_load"] = {
        "targets": headline["targets"], "moving_regions": headline["moving_regions"],
        "shape": list(headline["shape"]), "side": headline["side"],
        "requests": {name: int(sum(len(r) for r in rs)) for name, _, rs in call[0]},
        "class_rows": head["rows"], "core_cycles_per_frame": head["cycles"],
        "bottleneck": head["bottleneck"], "by_stage": head["by_stage"],
        "core_mhz_for_50hz": head["core_mhz_for_50hz"],
        "host_ms_per_target": round(float(np.mean(per_track)), 2) if per_track else None}
    doc["seconds"] = round(time.perf_counter() - start, 1)
    return doc


def run_from_args(args):
    return run(args.data, sequences=args.sequences,
               detector=Detector.load(args.detector) if args.detector else None,
               backend=args.backend, max_frames=args.max_frames,
               image_scale=args.image_scale or DEFAULT_IMAGE_SCALE, motion=not args.no_motion,
               budget_every=args.budget_every)
