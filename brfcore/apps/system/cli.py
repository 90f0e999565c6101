"""`brfcore run`: the vision system on a video; a hook for brfcore.cli.

The system is imported when the command runs (lazy imports keep `brfcore
--help` fast)."""

import json
import sys

import numpy as np

from ...arguments import (BACKENDS, Progress, StopSignals, add_bench, add_sequences, at_least,
                          warn)
from ...outputs import Output, check_output
from ..media import DEFAULT_FPS, VideoWriter, read_frames, source_fps
from ..track.cli import add_video_out, finish_outputs, parse_box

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


def cmd_run(args):
    """Every output is checked before the first frame; the results are written
    a line per frame; SIGINT or SIGTERM stops after the frame in hand with
    the files finished (exit code 128 + the signal); an error keeps the
    frames done."""
    from ..detect.detector import Detector, default_detector
    from ..track.tracker import TrackerConfig
    from ...driver import open_core
    from .motion import MotionConfig
    from .system import SystemConfig, VisionSystem, system_params
    check_output(args.output)
    video = VideoWriter(args.video_out, args.fps or DEFAULT_FPS) if args.video_out else None
    count, frames = read_frames(args.source)
    if video and not args.fps:
        video.fps = source_fps(args.source)
    if args.max_frames:
        count = min(count, args.max_frames)
    detector = Detector.load(args.detector) if args.detector else default_detector()
    tracker = TrackerConfig() if args.hypotheses is None else \
        TrackerConfig(hypotheses=args.hypotheses)
    config = SystemConfig(detect=not args.no_detect, motion=args.motion,
                          max_targets=args.max_targets, image_scale=args.image_scale,
                          tracker=tracker,
                          motion_config=MotionConfig(max_regions=args.max_regions))
    progress = None if args.quiet else Progress("run", count)
    system, lines, done = None, Output(args.output, partial=f"{args.output}.partial"), 0
    totals = {"detections": 0, "tracks": 0, "moving": 0}

    def finish(failed):
        if progress and done < count:
            print(file=sys.stderr)
        finish_outputs(lines, done, video, failed=failed)

    with StopSignals() as stop:
        try:
            for n, frame in enumerate(frames):
                if n >= count:
                    break
                if system is None:
                    params = system_params(detector, frame.shape[:2], config)
                    system = VisionSystem(open_core(args.backend, params), detector, config)
                    if args.box:
                        system.add_tracks(args.box)
                    shape = frame.shape[:2]
                elif frame.shape[:2] != shape:
                    raise ValueError(f"frame {n} is {frame.shape[1]} x {frame.shape[0]} but "
                                     f"the first frame is {shape[1]} x {shape[0]}: allowed "
                                     f"frames of one size")
                report = system.step(frame)
                lines.file.write(json.dumps(report.to_json(), separators=(",", ":")) + "\n")
                lines.file.flush()
                done += 1
                totals["detections"] += len(report.detections)
                totals["moving"] += len(report.regions)
                totals["tracks"] = system.next_id
                if video:
                    video.write(annotate(frame, report))
                if progress:
                    progress(n + 1)
                if stop.signal:
                    break
        except BaseException:
            finish(failed=True)
            raise
    finish(failed=False)
    if system is None:
        raise ValueError(f"{args.source}: no frame")
    if stop.signal:
        print(f"brfcore: stopped by {stop.signal.name} after {done} of {count} frames",
              file=sys.stderr, flush=True)
    elif done < count:
        warn(f"{args.source}: read {done} of the {count} frames it holds (the file is cut "
             f"short or damaged): ran on {done}")
    wrote = f"; annotated video {video.path} ({video.frames} frames)" if video else ""
    print(f"wrote {lines.path}: {done} frames, {totals['detections']} detections, "
          f"{totals['tracks']} track(s), {totals['moving']} moving regions{wrote}")
    return stop.exit_code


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
                        "when done or stopped)")
    add_video_out(p)
    p.add_argument("--backend", default="model", choices=BACKENDS)
    p.add_argument("--max-frames", type=at_least(1), default=None,
                   help="run on the first N frames only")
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
    p.add_argument("--max-frames", type=at_least(1), default=None,
                   help="system: the first N frames of each sequence")
    p.add_argument("--budget-every", type=at_least(1), default=10, metavar="N",
                   help="system: the core budget of every N-th frame's call (default 10)")
