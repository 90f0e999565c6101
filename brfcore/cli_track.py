"""The `brfcore track` command and the `brfcore bench tracking` benchmark's arguments."""

import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["add_commands", "add_bench_arguments", "bench_from_args", "read_frames",
           "source_fps", "parse_box", "write_boxes", "VideoWriter"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
DEFAULT_FPS = 25.0                      # of an annotated video made from a folder of frames
VIDEO_HINT = ("a video file FFmpeg decodes (e.g. .mp4, .avi, .mkv, .mov) or a folder of "
              f"frames ({', '.join(IMAGE_SUFFIXES)})")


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


def _pyav():
    try:
        import av                                         # noqa: F401  (imageio's plugin)
    except ImportError:
        raise OSError("reading or writing video needs PyAV (a dependency of brfcore: "
                      "pip install av)") from None


def read_frames(source):
    """(frame count, generator of 8-bit grey frames) of a folder of images
    (sorted by name) or of a video file (imageio's PyAV plugin: FFmpeg's
    formats). OSError when the source cannot be read, naming it and what
    can be read."""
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
    _pyav()
    count = _video_frame_count(source)
    return count, _video_frames(source, to_grey)


def _cannot_read(source, err):
    reason = getattr(err, "strerror", None) or str(err)       # FFmpeg's text, not its errno
    return OSError(f"cannot read {source} as a video ({reason}); expected {VIDEO_HINT}")


def _video_frame_count(source):
    """Frames of the first video stream: the container's count, else its packets counted."""
    import av
    try:
        with av.open(str(source)) as container:
            if not container.streams.video:
                raise ValueError("no video stream")
            stream = container.streams.video[0]
            if stream.frames:
                return int(stream.frames)
            return sum(1 for packet in container.demux(stream) if packet.size)
    except Exception as err:          # FFmpeg's errors are of many kinds (not all OSError)
        raise _cannot_read(source, err) from None


def _video_frames(source, to_grey):
    import imageio.v3 as iio
    n = 0
    try:
        for frame in iio.imiter(source, plugin="pyav"):
            yield to_grey(frame)
            n += 1
    except Exception as err:
        raise OSError(f"{source}: decoding failed at frame {n} ({type(err).__name__}: "
                      f"{err})") from None


def source_fps(source, default=DEFAULT_FPS):
    """Frames per second of a video file (its stream's average rate), else `default`."""
    source = Path(source)
    if source.is_dir():
        return float(default)
    import av
    try:
        with av.open(str(source)) as container:
            rate = container.streams.video[0].average_rate
        return float(rate) if rate else float(default)
    except Exception:
        return float(default)


class VideoWriter:
    """RGB frames to a video file through imageio's PyAV plugin: H.264 for
    .mp4, .mkv, .mov and .avi, VP9 for .webm, both 4:2:0 (yuv420p), so odd
    frame sizes are padded by one pixel at the right / bottom; other names are
    refused. The file is opened on the first frame."""

    CODECS = {".mp4": "libx264", ".mkv": "libx264", ".mov": "libx264", ".avi": "libx264",
              ".webm": "libvpx-vp9"}

    def __init__(self, path, fps=DEFAULT_FPS):
        self.path, self.fps, self.frames, self._file = Path(path), float(fps), 0, None
        if not self.fps > 0:
            raise ValueError(f"fps = {fps}: allowed > 0")
        if self.path.suffix.lower() not in self.CODECS:
            raise ValueError(f"{self.path}: allowed a video name ending in "
                             f"{', '.join(self.CODECS)}")
        _pyav()

    def write(self, rgb):
        import imageio.v3 as iio
        rgb = np.ascontiguousarray(rgb, np.uint8)
        h, w = rgb.shape[:2]
        rgb = np.pad(rgb, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        if self._file is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = iio.imopen(self.path, "w", plugin="pyav")
            self._file.init_video_stream(self.CODECS[self.path.suffix.lower()],
                                         fps=self.fps,
                                         pixel_format="yuv420p")
        self._file.write_frame(rgb)
        self.frames += 1

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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
    config = TrackerConfig() if args.hypotheses is None else \
        TrackerConfig(hypotheses=args.hypotheses)
    params = default_track_params(len(args.box), config.hypotheses)
    dictionary = None
    if args.dictionary:
        from .model import Dictionary
        dictionary = Dictionary.load(args.dictionary)
    out_dir = Path(args.frames_out) if args.frames_out else None
    if out_dir:
        out_dir.mkdir(parents=True, exist_ok=True)
    video = None
    if args.video_out:
        video = VideoWriter(args.video_out, args.fps or source_fps(args.source))
    progress = None if args.quiet else _Progress(count)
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
    p.add_argument("--video-out", metavar="FILE",
                   help="write an annotated video (.mp4, .mkv, .mov, .avi: H.264; .webm: VP9)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of --video-out (default: the source video's, "
                        f"{DEFAULT_FPS:g} for a folder)")
    p.add_argument("--backend", default="model",
                   choices=("model", "amaranth", "icarus", "verilator"))
    p.add_argument("--scores", choices=("core", "host"), default="core",
                   help="window scores from the core's class matrix, or on the host from FVs")
    p.add_argument("--hypotheses", type=int, default=None, metavar="N",
                   help="hypotheses per target, 1..5 (default: TrackerConfig's; "
                        "fewer fit more targets in one core frame)")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--dictionary", help="dictionary JSON (default: the embedded one)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(run=cmd_track)


def add_bench_arguments(p):
    """The `bench tracking` options (on the shared `bench` parser)."""
    p.add_argument("--trackers", nargs="+", help="tracking: only these trackers")
    p.add_argument("--max-frames", type=int, default=None,
                   help="tracking: the first N frames of each sequence")
    from .bench_track import START_SHIFTS
    p.add_argument("--starts", type=int, default=len(START_SHIFTS),
                   help=f"tracking: run every tracker from N starts, the first box shifted by "
                        f"up to a pixel (1..{len(START_SHIFTS)}; default {len(START_SHIFTS)}, "
                        f"every such shift; 1: the one-pass evaluation): scores are the "
                        f"means, the spread is listed")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="tracking: N runs at a time (a tracker from one start), each in a "
                        "process of its own on one thread (default: one per CPU); the "
                        "scores do not depend on it")


def bench_from_args(args):
    from .bench_track import TRACKERS, run_benchmark
    if not args.data:
        raise ValueError("bench tracking needs --data DIR (sequences in the MILTrack layout)")
    return run_benchmark(args.data, trackers=tuple(args.trackers or TRACKERS),
                         sequences=args.sequences, max_frames=args.max_frames,
                         backend=args.backend, starts=args.starts, jobs=args.jobs)
