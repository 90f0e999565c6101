"""`brfcore run`: the vision system on a video; a hook for brfcore.cli.

The system is imported when the command runs (lazy imports keep `brfcore
--help` fast)."""

import json
import os
import sys
from pathlib import Path

import numpy as np

from ...arguments import BACKENDS, Progress, add_bench, add_sequences
from ..media import VideoWriter, read_frames, source_fps
from ..track.cli import add_video_out, parse_box

__all__ = ["add_commands", "add_benches", "cmd_run", "annotate"]

TRACK_COLOURS = [(255, 40, 40), (40, 220, 40), (60, 120, 255), (255, 200, 0), (255, 0, 255),
                 (0, 230, 230)]


def annotate(grey, report):
    """An RGB copy of a grey frame with what `report` (FrameReport) found:
    detections thin white, moving regions orange (the detector's object) or
    grey, tracks in a colour of their id (dark grey while lost)."""
    from skimage.draw import rectangle_perimeter
    rgb = np.repeat(np.asarray(grey)[:, :, None], 3, axis=2)

    def box(x, y, w, h, colour, thick=1):
        for grow in range(thick):
            rr, cc = rectangle_perimeter((y - grow, x - grow), end=(y + h - 1 + grow,
                                                                     x + w - 1 + grow),
                                         shape=rgb.shape[:2], clip=True)
            rgb[rr, cc] = colour

    for r0, c0, r1, c1 in report.detections.boxes.tolist():
        box(c0, r0, c1 - c0 + 1, r1 - r0 + 1, (255, 255, 255))
    for (x, y, w, h), target in zip(report.regions.tolist(), report.labels):
        box(x, y, w, h, (255, 140, 0) if target else (150, 150, 150))
    for track_id, x, y, w, h, lost in report.tracks:
        box(x, y, w, h, (90, 90, 90) if lost else TRACK_COLOURS[track_id % len(TRACK_COLOURS)],
            thick=2)
    return rgb


def _partial(path):
    return path.with_name(path.name + ".partial")


def _check_output(path):
    """Refuse an output that cannot be written, before any work."""
    if path.is_dir():
        raise OSError(f"{path} is a folder: allowed a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OSError(f"{parent}: no such folder (for {path})")
    if not os.access(parent, os.W_OK):
        raise OSError(f"{parent}: not writable (for {path})")


def cmd_run(args):
    from ..detect.detector import Detector, default_detector
    from ..track.tracker import TrackerConfig
    from ...driver import open_core
    from .motion import MotionConfig
    from .system import SystemConfig, VisionSystem, system_params
    out = Path(args.output)
    _check_output(out)
    count, frames = read_frames(args.source)
    if args.max_frames:
        count = min(count, args.max_frames)
    detector = Detector.load(args.detector) if args.detector else default_detector()
    tracker = TrackerConfig() if args.hypotheses is None else \
        TrackerConfig(hypotheses=args.hypotheses)
    config = SystemConfig(detect=not args.no_detect, motion=args.motion,
                          max_targets=args.max_targets, image_scale=args.image_scale,
                          tracker=tracker,
                          motion_config=MotionConfig(max_regions=args.max_regions))
    video = VideoWriter(args.video_out, args.fps or source_fps(args.source)) \
        if args.video_out else None
    progress = None if args.quiet else Progress("run", count)
    system, done, partial = None, 0, _partial(out)
    totals = {"detections": 0, "tracks": 0, "moving": 0}
    try:
        with open(partial, "w") as lines:
            for n, frame in enumerate(frames):
                if n >= count:
                    break
                if system is None:
                    params = system_params(detector, frame.shape[:2], config)
                    system = VisionSystem(open_core(args.backend, params), detector, config)
                    if args.box:
                        system.add_tracks(args.box)
                report = system.step(frame)
                lines.write(json.dumps(report.to_json(), separators=(",", ":")) + "\n")
                lines.flush()
                done += 1
                totals["detections"] += len(report.detections)
                totals["moving"] += len(report.regions)
                totals["tracks"] = system.next_id
                if video:
                    video.write(annotate(frame, report))
                if progress:
                    progress(n + 1)
    except BaseException:
        if not done:
            partial.unlink(missing_ok=True)
        else:
            print(f"brfcore: the {done} frame(s) done are in {partial}", file=sys.stderr,
                  flush=True)
        raise
    finally:
        if video:
            video.close()
    if system is None:
        partial.unlink()
        raise ValueError(f"{args.source}: no frame")
    os.replace(partial, out)
    wrote = f"; annotated video {video.path} ({video.frames} frames)" if video else ""
    print(f"wrote {out}: {done} frames, {totals['detections']} detections, "
          f"{totals['tracks']} track(s), {totals['moving']} moving regions{wrote}")
    return 0


def add_commands(subparsers):
    p = subparsers.add_parser(
        "run", help="the vision system on a video: detection, tracking and moving regions "
                    "at once, one core call per frame")
    p.add_argument("source", help="a folder of frames (sorted by name) or a video file")
    p.add_argument("--detector", help="a detector file from train-detector (default: the "
                                      "bundled face detector); it finds the targets and "
                                      "scores the moving regions")
    p.add_argument("--box", type=parse_box, action="append", metavar="x,y,w,h",
                   help="also track this box from the first frame; repeat for several")
    p.add_argument("--motion", action="store_true",
                   help="find moving regions (OpenCV MOG2) and classify them on the core")
    p.add_argument("--no-detect", action="store_true",
                   help="no detection: track the --box targets only")
    p.add_argument("--max-targets", type=int, default=20, metavar="N",
                   help="tracks at most (each a class row per hypothesis; default 20)")
    p.add_argument("--max-regions", type=int, default=10, metavar="N",
                   help="moving regions classified per frame, the largest (default 10)")
    p.add_argument("--hypotheses", type=int, default=None, metavar="N",
                   help="hypotheses per track, 1..5 (default: TrackerConfig's)")
    p.add_argument("--image-scale", type=float, default=1.0,
                   help="the detector's resize of the frame (it finds objects of its window "
                        "/ (image scale x its scales) pixels)")
    p.add_argument("-o", "--output", default="results.jsonl",
                   help="one JSON line per frame: detections, tracks with ids, moving "
                        "regions with labels (written as it goes to OUTPUT.partial, renamed "
                        "when done)")
    add_video_out(p)
    p.add_argument("--backend", default="model", choices=BACKENDS)
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(run=cmd_run)


def _bench_system(args):
    from .bench import run_from_args
    return run_from_args(args)


def add_benches(benches):
    p = add_bench(benches, "system", "the vision system on annotated sequences: detection, "
                  "tracks started from it, moving regions, the core's budget", _bench_system)
    add_sequences(p, "all")
    p.add_argument("--detector", help="system: a detector file (default: the bundled one)")
    p.add_argument("--image-scale", type=float, default=None,
                   help="system: the detector's resize of the frame (default: "
                        "apps.system.bench.DEFAULT_IMAGE_SCALE, bench detect's)")
    p.add_argument("--no-motion", action="store_true", help="system: no moving regions")
    p.add_argument("--max-frames", type=int, default=None,
                   help="system: the first N frames of each sequence")
    p.add_argument("--budget-every", type=int, default=10, metavar="N",
                   help="system: the core budget of every N-th frame's call (default 10)")
