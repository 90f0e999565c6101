"""The `brfcore track` command and `brfcore bench tracking`: hooks for brfcore.cli.

The tracker and the benchmark are imported when a command runs (lazy
imports: they keep `brfcore --help` fast)."""

import argparse
from pathlib import Path

import numpy as np

from ...arguments import BACKENDS, Progress, add_bench, add_sequences
from ..media import DEFAULT_FPS, VideoWriter, read_frames, source_fps

__all__ = ["add_commands", "add_benches", "add_video_out", "parse_box", "write_boxes"]


def parse_box(text):
    """x,y,w,h (numbers, w and h > 0) from a command-line string."""
    try:
        box = [float(v) for v in text.split(",")]
    except ValueError:
        box = []
    if len(box) != 4 or box[2] <= 0 or box[3] <= 0:
        raise argparse.ArgumentTypeError(f"box {text!r} is not x,y,w,h (w, h > 0)")
    return box


def add_video_out(p):
    """--video-out FILE and its --fps, for a command that annotates a video."""
    p.add_argument("--video-out", metavar="FILE",
                   help="write an annotated video (.mp4, .mkv, .mov, .avi: H.264; .webm: VP9)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of --video-out (default: the source video's, "
                        f"{DEFAULT_FPS:g} for a folder)")


def write_boxes(path, boxes, lost):
    """boxes (F, T, 4): .csv gets frame,target,x,y,w,h,lost rows with a header;
    any other name the MILTrack layout, one row per frame: x,y,w,h of each target."""
    path = Path(path)
    with open(path, "w") as f:
        if path.suffix.lower() == ".csv":
            f.write("frame,target,x,y,w,h,lost\n")
            for n, (row, gone) in enumerate(zip(boxes, lost)):
                for t, (box, g) in enumerate(zip(row, gone)):
                    f.write(f"{n},{t}," + ",".join(f"{v:.2f}" for v in box) + f",{int(g)}\n")
        else:
            for row in boxes:
                f.write(",".join(f"{v:.2f}" for v in row.reshape(-1)) + "\n")


def _annotate(frame, boxes, lost):
    from skimage.draw import rectangle_perimeter
    rgb = np.repeat(frame[:, :, None], 3, axis=2)
    colours = [(255, 40, 40), (40, 220, 40), (60, 120, 255), (255, 200, 0), (255, 0, 255),
               (0, 230, 230)]
    for t, (box, gone) in enumerate(zip(boxes, lost)):
        x, y, w, h = box
        for grow in (0, 1):
            rr, cc = rectangle_perimeter((y - grow, x - grow), end=(y + h + grow, x + w + grow),
                                         shape=frame.shape, clip=True)
            rgb[rr, cc] = (128, 128, 128) if gone else colours[t % len(colours)]
    return rgb


def cmd_track(args):
    from .tracker import Tracker, TrackerConfig, default_track_params
    count, frames = read_frames(args.source)
    if args.max_frames:
        count = min(count, args.max_frames)
    config = TrackerConfig() if args.hypotheses is None else \
        TrackerConfig(hypotheses=args.hypotheses)
    params = default_track_params(len(args.box), config.hypotheses)
    dictionary = None
    if args.dictionary:
        from ...model import Dictionary
        dictionary = Dictionary.load(args.dictionary)
    out_dir = Path(args.frames_out) if args.frames_out else None
    if out_dir:
        out_dir.mkdir(parents=True, exist_ok=True)
    video = None
    if args.video_out:
        video = VideoWriter(args.video_out, args.fps or source_fps(args.source))
    progress = None if args.quiet else Progress("track", count)
    tracker, boxes, lost = None, [], []
    try:
        for n, frame in enumerate(frames):
            if n >= count:
                break
            if tracker is None:
                tracker = Tracker(args.box, backend=args.backend, params=params,
                                  dictionary=dictionary, config=config,
                                  scores=args.scores)
                boxes.append(tracker.start(frame))
            else:
                boxes.append(tracker.update(frame))
            lost.append(tracker.lost)
            if out_dir or video:
                annotated = _annotate(frame, boxes[-1], lost[-1])
            if out_dir:
                from skimage.io import imsave
                imsave(out_dir / f"frame{n:05d}.png", annotated, check_contrast=False)
            if video:
                video.write(annotated)
            if progress:
                progress(n + 1)
    finally:
        if video:
            video.close()
    if tracker is None:
        raise ValueError(f"{args.source}: no frame")
    write_boxes(args.output, np.array(boxes), np.array(lost))
    wrote = [f"annotated frames in {out_dir}"] if out_dir else []
    if video:
        wrote.append(f"annotated video {video.path} ({video.frames} frames, "
                     f"{video.fps:g} fps)")
    print(f"wrote {args.output}: {len(boxes)} frames, {len(args.box)} target(s)"
          + "".join(f"; {w}" for w in wrote))
    return 0


def add_commands(subparsers):
    p = subparsers.add_parser("track", help="track boxes through a video or a folder of frames")
    p.add_argument("source", help="a folder of frames (sorted by name) or a video file "
                                  "(whatever FFmpeg decodes: .mp4, .avi, .mkv, ...)")
    p.add_argument("--box", type=parse_box, action="append", required=True,
                   metavar="x,y,w,h",
                   help="the target's box on the first frame (top-left corner, size, pixels); "
                        "repeat for several targets")
    p.add_argument("-o", "--output", default="boxes.txt",
                   help="boxes file: MILTrack rows x,y,w,h (per target) or, for .csv, "
                        "frame,target,x,y,w,h,lost")
    p.add_argument("--frames-out", metavar="DIR", help="write annotated PNG frames there")
    add_video_out(p)
    p.add_argument("--backend", default="model", choices=BACKENDS)
    p.add_argument("--scores", choices=("core", "host"), default="core",
                   help="window scores from the core's class matrix, or on the host from FVs")
    p.add_argument("--hypotheses", type=int, default=None, metavar="N",
                   help="hypotheses per target, 1..5 (default: TrackerConfig's; "
                        "fewer fit more targets in one core frame)")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--dictionary", help="dictionary JSON (default: the embedded one)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(run=cmd_track)


def _bench_tracking(args):
    from .bench import START_SHIFTS, TRACKERS, run_benchmark
    starts = len(START_SHIFTS) if args.starts is None else args.starts
    return run_benchmark(args.data, trackers=tuple(args.trackers or TRACKERS),
                         sequences=args.sequences, max_frames=args.max_frames,
                         backend=args.backend, starts=starts, jobs=args.jobs)


def add_benches(benches):
    p = add_bench(benches, "tracking", "tracking on MILTrack-layout sequences, ours and "
                  "OpenCV's", _bench_tracking)
    add_sequences(p, "all")
    p.add_argument("--trackers", nargs="+", help="tracking: only these trackers")
    p.add_argument("--max-frames", type=int, default=None,
                   help="tracking: the first N frames of each sequence")
    p.add_argument("--starts", type=int, default=None,
                   help="tracking: run every tracker from N starts, the first box shifted by "
                        "up to a pixel (default: every such shift, the nine of "
                        "apps.track.bench.START_SHIFTS; 1: the one-pass evaluation): scores "
                        "are the means, the spread is listed")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="tracking: N runs at a time (a tracker from one start), each in a "
                        "process of its own on one thread (default: one per CPU); the "
                        "scores do not depend on it")
