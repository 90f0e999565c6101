"""The `brfcore track` command and the `brfcore bench tracking` benchmark's arguments."""

import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["add_commands", "add_bench_arguments", "bench_from_args", "read_frames",
           "parse_box", "write_boxes"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


def parse_box(text):
    """x,y,w,h (numbers, w and h > 0) from a command-line string."""
    import argparse
    try:
        box = [float(v) for v in text.split(",")]
    except ValueError:
        box = []
    if len(box) != 4 or box[2] <= 0 or box[3] <= 0:
        raise argparse.ArgumentTypeError(f"box {text!r} is not x,y,w,h (w, h > 0)")
    return box


def read_frames(source):
    """The frames of a folder of images (sorted by name) or of a video file
    (whatever imageio can read), as 8-bit grey; a generator."""
    from .model.images import to_grey
    source = Path(source)
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise OSError(f"no image ({', '.join(IMAGE_SUFFIXES)}) in {source}")
        from skimage.io import imread
        return len(files), (to_grey(imread(p)) for p in files)
    if not source.is_file():
        raise OSError(f"{source}: no such file or folder")
    import imageio.v3 as iio
    try:
        count = iio.improps(source).shape[0]
    except Exception as e:                 # imageio raises many kinds for unknown formats
        raise OSError(f"cannot read {source} as a video: {e}") from None
    return count, (to_grey(f) for f in iio.imiter(source))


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


class _Progress:
    """A plain progress line on stderr: frames done of all, and the rate."""

    def __init__(self, total, stream=None):
        self.total, self.start = total, time.perf_counter()
        self.stream = sys.stderr if stream is None else stream     # the stderr of now

    def __call__(self, done):
        rate = done / max(1e-9, time.perf_counter() - self.start)
        width = 30
        filled = int(width * done / self.total) if self.total else width
        self.stream.write(f"\rtrack [{'#' * filled}{'.' * (width - filled)}] {done}/"
                          f"{self.total} frames, {rate:.1f} fps")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def cmd_track(args):
    from .track import Tracker, TrackerConfig, default_track_params
    count, frames = read_frames(args.source)
    if args.max_frames:
        count = min(count, args.max_frames)
    params = default_track_params(len(args.box))
    dictionary = None
    if args.dictionary:
        from .model import Dictionary
        dictionary = Dictionary.load(args.dictionary)
    out_dir = Path(args.frames_out) if args.frames_out else None
    if out_dir:
        out_dir.mkdir(parents=True, exist_ok=True)
    progress = None if args.quiet else _Progress(count)
    tracker, boxes, lost = None, [], []
    for n, frame in enumerate(frames):
        if n >= count:
            break
        if tracker is None:
            tracker = Tracker(args.box, backend=args.backend, params=params,
                              dictionary=dictionary, config=TrackerConfig(), scores=args.scores)
            boxes.append(tracker.start(frame))
        else:
            boxes.append(tracker.update(frame))
        lost.append(tracker.lost)
        if out_dir:
            from skimage.io import imsave
            imsave(out_dir / f"frame{n:05d}.png", _annotate(frame, boxes[-1], lost[-1]),
                   check_contrast=False)
        if progress:
            progress(n + 1)
    if tracker is None:
        raise ValueError(f"{args.source}: no frame")
    write_boxes(args.output, np.array(boxes), np.array(lost))
    print(f"wrote {args.output}: {len(boxes)} frames, {len(args.box)} target(s)"
          + (f"; annotated frames in {out_dir}" if out_dir else ""))
    return 0


def add_commands(subparsers):
    p = subparsers.add_parser("track", help="track boxes through a video or a folder of frames")
    p.add_argument("source", help="a folder of frames (sorted by name) or a video file")
    p.add_argument("--box", type=parse_box, action="append", required=True,
                   metavar="x,y,w,h",
                   help="the target's box on the first frame (top-left corner, size, pixels); "
                        "repeat for several targets")
    p.add_argument("-o", "--output", default="boxes.txt",
                   help="boxes file: MILTrack rows x,y,w,h (per target) or, for .csv, "
                        "frame,target,x,y,w,h,lost")
    p.add_argument("--frames-out", metavar="DIR", help="write annotated PNG frames there")
    p.add_argument("--backend", default="model",
                   choices=("model", "amaranth", "icarus", "verilator"))
    p.add_argument("--scores", choices=("core", "host"), default="core",
                   help="window scores from the core's class matrix, or on the host from FVs")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--dictionary", help="dictionary JSON (default: the embedded one)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(run=cmd_track)


def add_bench_arguments(p):
    """The `bench tracking` options (on the shared `bench` parser)."""
    p.add_argument("--trackers", nargs="+", help="tracking: only these trackers")
    p.add_argument("--max-frames", type=int, default=None,
                   help="tracking: the first N frames of each sequence")


def bench_from_args(args):
    from .bench_track import TRACKERS, run_benchmark
    if not args.data:
        raise ValueError("bench tracking needs --data DIR (sequences in the MILTrack layout)")
    return run_benchmark(args.data, trackers=tuple(args.trackers or TRACKERS),
                         sequences=args.sequences, max_frames=args.max_frames,
                         backend=args.backend)
