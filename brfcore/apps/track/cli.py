"""The `brfcore track` command and `brfcore bench tracking`: hooks for brfcore.cli.

The tracker and the benchmark are imported when a command runs (lazy
imports: they keep `brfcore --help` fast)."""

import argparse
import sys

import numpy as np

from ...arguments import (BACKENDS, Progress, StopSignals, add_bench, add_sequences, at_least,
                          load_dictionary, positive, warn)
from ...outputs import Output, check_folder, check_output, replacing_path
from ..media import DEFAULT_FPS, VideoWriter, read_frames, source_fps

__all__ = ["add_commands", "add_benches", "add_video_out", "parse_box", "write_boxes",
           "BoxLog", "finish_outputs"]


def parse_box(text):
    """x,y,w,h (finite numbers, w and h > 0) from a command-line string."""
    try:
        box = [float(v) for v in text.split(",")]
    except ValueError:
        box = []
    if len(box) != 4 or not np.isfinite(box).all() or box[2] <= 0 or box[3] <= 0:
        raise argparse.ArgumentTypeError(f"box {text!r} is not x,y,w,h (w, h > 0)")
    return box


def add_video_out(p):
    """--video-out FILE and its --fps, for a command that annotates a video."""
    p.add_argument("--video-out", metavar="FILE",
                   help="write an annotated video (.mp4, .mkv, .mov, .avi: H.264; .webm: VP9)")
    p.add_argument("--fps", type=positive, default=None,
                   help="frame rate of --video-out (default: the source video's, "
                        f"{DEFAULT_FPS:g} for a folder)")


class BoxLog:
    """The boxes file of a tracking run, a line per frame as the frames are
    tracked, flushed, to NAME.partial, renamed into place by commit()
    (brfcore.outputs.Output). `.csv`: frame,target,x,y,w,h,lost rows with a
    header; any other name the MILTrack layout, one row per frame, x,y,w,h of
    each target, a lost target marked by a comment at the end of the row
    (`# lost: 0 2`, targets 0 and 2), which readers of the layout skip."""

    def __init__(self, path):
        self.out = Output(path, partial=f"{path}.partial")
        self.path, self.frames = self.out.path, 0
        self.lost = None
        self.csv = self.path.suffix.lower() == ".csv"
        if self.csv:
            self.out.file.write("frame,target,x,y,w,h,lost\n")

    def write(self, boxes, lost):
        """The next frame's boxes (T, 4) and which targets are lost (T,)."""
        boxes, lost = np.asarray(boxes, float).reshape(-1, 4), np.asarray(lost, bool)
        f, n = self.out.file, self.frames
        if self.csv:
            for t, (box, gone) in enumerate(zip(boxes, lost)):
                f.write(f"{n},{t}," + ",".join(f"{v:.2f}" for v in box) + f",{int(gone)}\n")
        else:
            row = ",".join(f"{v:.2f}" for v in boxes.reshape(-1))
            if lost.any():
                row += "  # lost: " + " ".join(map(str, np.flatnonzero(lost).tolist()))
            f.write(row + "\n")
        f.flush()
        self.lost = lost.astype(int) if self.lost is None else self.lost + lost
        self.frames += 1

    def commit(self):
        return self.out.commit()

    def discard(self):
        self.out.discard()


def write_boxes(path, boxes, lost):
    """boxes (F, T, 4) and lost (F, T) to `path` in BoxLog's layout, at once."""
    log = BoxLog(path)
    try:
        for row, gone in zip(np.asarray(boxes), np.asarray(lost)):
            log.write(row, gone)
    except BaseException:
        log.discard()
        raise
    return log.commit()


def finish_outputs(out, frames, video, *, failed):
    """End the outputs of a run of `frames` frames (`out` a brfcore.outputs
    Output, `video` a VideoWriter or None): renamed into place; with
    `failed` (an error half-way) kept beside their names as NAME.partial and
    told on stderr, the names left as they were. No frame: no file."""
    kept = [] if video is None else [video.close(failed=failed)]
    if not frames:
        out.discard()
        return
    if not failed:
        out.commit()
        return
    kept = [str(out.keep_partial())] + [str(k) for k in kept if k]
    print(f"brfcore: the {frames} frame(s) done are in {' and '.join(kept)}", file=sys.stderr,
          flush=True)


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
    """Every output is checked before the first frame; the boxes are written
    a line per frame; SIGINT or SIGTERM stops after the frame in hand with
    the files finished (exit code 128 + the signal); an error keeps the
    frames done."""
    from skimage.io import imsave
    from .tracker import Tracker, TrackerConfig, default_track_params
    check_output(args.output)
    out_dir = check_folder(args.frames_out, make=True) if args.frames_out else None
    video = VideoWriter(args.video_out, args.fps or DEFAULT_FPS) if args.video_out else None
    count, frames = read_frames(args.source)
    if video and not args.fps:
        video.fps = source_fps(args.source)
    if args.max_frames:
        count = min(count, args.max_frames)
    config = TrackerConfig() if args.hypotheses is None else \
        TrackerConfig(hypotheses=args.hypotheses)
    params = default_track_params(len(args.box), config.hypotheses)
    dictionary = load_dictionary(args.dictionary) if args.dictionary else None
    progress = None if args.quiet else Progress("track", count)
    tracker, log = None, BoxLog(args.output)
    with StopSignals() as stop:
        try:
            for n, frame in enumerate(frames):
                if n >= count:
                    break
                if tracker is None:
                    tracker = Tracker(args.box, backend=args.backend, params=params,
                                      dictionary=dictionary, config=config,
                                      scores=args.scores)
                    boxes = tracker.start(frame)
                else:
                    boxes = tracker.update(frame)
                log.write(boxes, tracker.lost)
                if out_dir or video:
                    annotated = _annotate(frame, boxes, tracker.lost)
                if out_dir:
                    with replacing_path(out_dir / f"frame{n:05d}.png") as temp:
                        imsave(temp, annotated, check_contrast=False)
                if video:
                    video.write(annotated)
                if progress:
                    progress(n + 1)
                if stop.signal:
                    break
        except BaseException:
            if progress and log.frames < count:
                print(file=sys.stderr)
            finish_outputs(log.out, log.frames, video, failed=True)
            raise
    if progress and log.frames < count:
        print(file=sys.stderr)
    finish_outputs(log.out, log.frames, video, failed=False)
    if tracker is None:
        raise ValueError(f"{args.source}: no frame")
    if stop.signal:
        print(f"brfcore: stopped by {stop.signal.name} after {log.frames} of {count} frames",
              file=sys.stderr, flush=True)
    elif log.frames < count:
        warn(f"{args.source}: read {log.frames} of the {count} frames it holds (the file is "
             f"cut short or damaged): tracked {log.frames}")
    wrote = [f"annotated frames in {out_dir}"] if out_dir else []
    if video:
        wrote.append(f"annotated video {video.path} ({video.frames} frames, "
                     f"{video.fps:g} fps)")
    lost = [f"target {t} lost on {k} frame(s)" for t, k in enumerate(log.lost) if k]
    print(f"wrote {log.path}: {log.frames} frames, {len(args.box)} target(s)"
          + "".join(f"; {w}" for w in lost + wrote))
    return stop.exit_code


def add_commands(subparsers):
    p = subparsers.add_parser("track", help="track boxes through a video or a folder of frames")
    p.add_argument("source", help="a folder of frames (sorted by name) or a video file "
                                  "(whatever FFmpeg decodes: .mp4, .avi, .mkv, ...)")
    p.add_argument("--box", type=parse_box, action="append", required=True,
                   metavar="x,y,w,h",
                   help="the target's box on the first frame (top-left corner, size, pixels); "
                        "repeat for several targets")
    p.add_argument("-o", "--output", default="boxes.txt",
                   help="boxes file, a line per frame as it is tracked: MILTrack rows "
                        "x,y,w,h (per target; '# lost: T...' after a row names the targets "
                        "lost on it) or, for .csv, frame,target,x,y,w,h,lost")
    p.add_argument("--frames-out", metavar="DIR", help="write annotated PNG frames there")
    add_video_out(p)
    p.add_argument("--backend", default="model", choices=BACKENDS)
    p.add_argument("--scores", choices=("core", "host"), default="core",
                   help="window scores from the core's class matrix, or on the host from FVs")
    p.add_argument("--hypotheses", type=int, default=None, metavar="N",
                   help="hypotheses per target, 1..5 (default: TrackerConfig's; "
                        "fewer fit more targets in one core frame)")
    p.add_argument("--max-frames", type=at_least(1), default=None,
                   help="track the first N frames only")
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
    p.add_argument("--max-frames", type=at_least(1), default=None,
                   help="tracking: the first N frames of each sequence")
    p.add_argument("--starts", type=at_least(1), default=None,
                   help="tracking: run every tracker from N starts, the first box shifted by "
                        "up to a pixel (default: every such shift, the nine of "
                        "apps.track.bench.START_SHIFTS; 1: the one-pass evaluation): scores "
                        "are the means, the spread is listed")
    p.add_argument("--jobs", type=at_least(1), default=None, metavar="N",
                   help="tracking: N runs at a time (a tracker from one start), each in a "
                        "process of its own on one thread (default: one per CPU); the "
                        "scores do not depend on it")
