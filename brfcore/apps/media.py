"""What the applications read and write: videos and annotated sequences
(images: model.images.read_image; output files: brfcore.outputs).

Videos: a folder of frames or a video file FFmpeg decodes (imageio's
PyAV plugin), and an annotated video written back. Sequences: folders in the
MILTrack layout (S/S_gt.txt, S/S_frames.txt, S/imgs/img%05d.png and the
published runs S/S_MIL_TR*.txt).
"""

from pathlib import Path

import numpy as np

from ..model.images import read_image, to_grey
from ..outputs import Output

__all__ = ["read_frames", "source_fps", "VideoWriter", "IMAGE_SUFFIXES",
           "DEFAULT_FPS", "find_sequences", "load_annotations", "load_sequence"]


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
DEFAULT_FPS = 25.0                      # of an annotated video made from a folder of frames
VIDEO_HINT = ("a video file FFmpeg decodes (e.g. .mp4, .avi, .mkv, .mov) or a folder of "
              f"frames ({', '.join(IMAGE_SUFFIXES)})")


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
    source = Path(source)
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise OSError(f"no image ({', '.join(IMAGE_SUFFIXES)}) in {source}")
        return len(files), (read_image(p) for p in files)
    if not source.is_file():
        raise OSError(f"{source}: no such file or folder")
    _pyav()
    count = _video_frame_count(source)
    return count, _video_frames(source)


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


def _video_frames(source):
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
    refused. The name is checked when the writer is made; the video is
    written to NAME.partial.SUFFIX beside it (brfcore.outputs.Output), opened
    on the first frame and renamed into place by close(): a run that is
    killed leaves no half-written file under the name."""

    CODECS = {".mp4": "libx264", ".mkv": "libx264", ".mov": "libx264", ".avi": "libx264",
              ".webm": "libvpx-vp9"}

    def __init__(self, path, fps=DEFAULT_FPS):
        self.path, self.fps, self.frames, self._file = Path(path), float(fps), 0, None
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps = {fps}: allowed a number > 0")
        if self.path.suffix.lower() not in self.CODECS:
            raise ValueError(f"{self.path}: allowed a video name ending in "
                             f"{', '.join(self.CODECS)}")
        _pyav()
        self._out = Output(self.path, None, partial=self.path.with_name(
            f"{self.path.stem}.partial{self.path.suffix}"))

    def write(self, rgb):
        import imageio.v3 as iio
        rgb = np.ascontiguousarray(rgb, np.uint8)
        h, w = rgb.shape[:2]
        rgb = np.pad(rgb, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        if self._file is None:
            self._file = iio.imopen(self._out.temp, "w", plugin="pyav")
            self._file.init_video_stream(self.CODECS[self.path.suffix.lower()],
                                         fps=self.fps,
                                         pixel_format="yuv420p")
        self._file.write_frame(rgb)
        self.frames += 1

    def close(self, failed=False):
        """Finish the video and rename it into place (no frame: no file);
        with `failed`, to NAME.partial.SUFFIX beside it instead (that path)."""
        if self._file is not None:
            self._file.close()
            self._file = None
            return self._out.keep_partial() if failed else self._out.commit()
        if not self._out.done:
            self._out.discard()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def find_sequences(data):
    """The sequence folders of `data` (those holding S_gt.txt and imgs/), sorted."""
    data = Path(data)
    if not data.is_dir():
        raise OSError(f"{data} is not a folder of tracking sequences")
    found = sorted(d for d in data.iterdir()
                   if (d / f"{d.name}_gt.txt").is_file() and (d / "imgs").is_dir())
    if not found:
        raise OSError(f"no sequence in {data}: expected S/S_gt.txt and S/imgs/ (MILTrack layout)")
    return found


def _numbers(path, count, what):
    """The rows of a text file of `count` comma-separated numbers per line
    (blank lines and `#` comments skipped), as an (N, count) float array;
    ValueError naming the file and the line otherwise."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file (expected {what} per line)") from None
    rows = []
    for n, line in enumerate(lines, 1):
        line = line.split("#")[0]
        if not line.strip():
            continue
        try:
            row = [float(v) for v in line.split(",")]
        except ValueError:
            row = []
        if len(row) != count or not np.isfinite(row).all():
            raise ValueError(f"{path}:{n}: expected {what}, not {line.strip()[:60]!r}")
        rows.append(row)
    return np.array(rows, np.float64).reshape(-1, count)


def _boxes(path):
    return _numbers(path, 4, "x,y,w,h (four numbers)")


def load_annotations(folder, max_frames=None):
    """{"name", "first", "gt" (F, 4), "published" [(F, 4)]} of one folder, no
    images; ValueError naming the file and line of a malformed row."""
    folder = Path(folder)
    name = folder.name
    frames_file = folder / f"{name}_frames.txt"
    span = _numbers(frames_file, 2, "first,last (two frame numbers)")
    if len(span) != 1 or (span != np.round(span)).any() or span[0, 1] < span[0, 0]:
        raise ValueError(f"{frames_file}: expected one line first,last (whole numbers, "
                         f"first <= last)")
    first, last = (int(v) for v in span[0])
    gt_file = folder / f"{name}_gt.txt"
    gt = _boxes(gt_file)
    if len(gt) != last - first + 1:
        raise ValueError(f"{gt_file}: {len(gt)} ground-truth rows for frames {first}..{last} "
                         f"({frames_file.name})")
    count = len(gt) if max_frames is None else min(len(gt), max_frames)
    published = [_boxes(p)[:count] for p in sorted(folder.glob(f"{name}_MIL_TR*.txt"))]
    return {"name": name, "first": first, "gt": gt[:count], "published": published}


def load_sequence(folder, max_frames=None):
    """load_annotations(folder) and "frames" [uint8], the grey images."""
    seq = load_annotations(folder, max_frames)
    images = Path(folder) / "imgs"
    first = seq["first"]
    seq["frames"] = [read_image(images / f"img{k:05d}.png")
                     for k in range(first, first + len(seq["gt"]))]
    return seq
