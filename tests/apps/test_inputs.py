"""The applications on careless inputs and interrupted runs: `brfcore track`
writes its boxes as it goes and finishes its files on SIGINT or SIGTERM,
refuses frames it cannot track, says when a video is cut short; `bench
tracking` names the bad line of an annotation file; `detect` refuses an
image too large for its memory."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from brfcore.cli import main
from helpers import synthetic_clip

FRAMES, SHAPE, BOX = 12, (96, 128), "43,27,24,24"


@pytest.fixture(scope="module")
def clip():
    frames, truth = synthetic_clip(FRAMES, SHAPE, [("astronaut", (24, 24), (30, 40))])
    return frames


def _folder(root, frames):
    root.mkdir()
    for n, frame in enumerate(frames):
        Image.fromarray(frame).save(root / f"f{n:03d}.png")
    return root


def _one_line(text, *needles):
    lines = text.strip().splitlines()
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_outputs_are_checked_before_the_first_frame(tmp_path, capsys, monkeypatch, clip):
    from brfcore.apps.track import tracker
    src = _folder(tmp_path / "frames", clip[:2])

    def never(*args, **kwargs):
        raise AssertionError("tracking started before the outputs were checked")
    monkeypatch.setattr(tracker.Tracker, "__init__", never)
    for argv in (["-o", str(tmp_path / "no" / "b.txt")],
                 ["-o", str(tmp_path)],
                 ["--video-out", str(tmp_path / "no" / "v.mp4")],
                 ["--frames-out", str(src / "f000.png")]):
        assert main(["track", str(src), "--box", BOX, "--quiet"] + argv) == 2
        _one_line(capsys.readouterr().err, "brfcore: error:", str(tmp_path))


def test_the_frames_done_are_kept_when_a_frame_fails(tmp_path, capsys, clip):
    """Boxes used to be written only after the last frame: an error lost them all.
    Frames of another size are refused (a shrinking frame left the box outside)."""
    frames = list(clip[:6])
    frames[4] = frames[4][:80, :100]
    src = _folder(tmp_path / "frames", frames)
    out = tmp_path / "b.txt"
    out.write_text("an earlier run\n")
    assert main(["track", str(src), "--box", BOX, "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "the 4 frame(s) done are in" in err and f"{out}.partial" in err
    assert "frame 4 is 100 x 80 but the first frame is 128 x 96" in err
    assert np.loadtxt(f"{out}.partial", delimiter=",").shape == (4, 4)
    assert out.read_text() == "an earlier run\n"


def test_a_box_outside_the_frame_is_refused(tmp_path, capsys, clip):
    src = _folder(tmp_path / "frames", clip[:2])
    assert main(["track", str(src), "--box", "400,300,24,24", "-o", str(tmp_path / "b.txt"),
                 "--quiet"]) == 2
    _one_line(capsys.readouterr().err, "has its centre outside the 128 x 96 frame")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


def test_a_box_at_negative_coordinates_is_parsed(tmp_path, capsys, clip):
    src = _folder(tmp_path / "frames", clip[:2])
    out = tmp_path / "b.csv"
    assert main(["track", str(src), "--box", "-10,-10,40,40", "-o", str(out), "--quiet"]) == 0
    assert out.read_text().splitlines()[1] == "0,0,-10.00,-10.00,40.00,40.00,0"


def test_lost_targets_are_marked_in_every_format(tmp_path, capsys, clip):
    """Noise frames after three real ones: the target is lost. The MILTrack
    rows say so in a comment the layout's readers skip."""
    rng = np.random.default_rng(0)
    frames = list(clip[:3]) + [rng.integers(0, 256, SHAPE).astype(np.uint8) for _ in range(3)]
    src = _folder(tmp_path / "frames", frames)
    txt, csv = tmp_path / "b.txt", tmp_path / "b.csv"
    for out in (txt, csv):
        assert main(["track", str(src), "--box", BOX, "-o", str(out), "--quiet"]) == 0
        assert "target 0 lost on 3 frame(s)" in capsys.readouterr().out
    rows = txt.read_text().splitlines()
    assert [r.endswith("# lost: 0") for r in rows] == [False] * 3 + [True] * 3
    assert np.loadtxt(txt, delimiter=",").shape == (6, 4)
    assert [r.split(",")[-1] for r in csv.read_text().splitlines()[1:]] == ["0"] * 3 + ["1"] * 3
    from brfcore.apps.media import _boxes
    assert _boxes(txt).shape == (6, 4)


def test_a_video_cut_short_is_said(tmp_path, capsys, clip):
    """An AVI cut at 60 %: its header lists every frame, few decode."""
    import imageio.v3 as iio
    whole = tmp_path / "whole.avi"
    iio.imwrite(whole, np.stack([np.repeat(f[:, :, None], 3, 2) for f in clip]),
                plugin="pyav", codec="libx264", fps=10)
    cut = tmp_path / "cut.avi"
    data = whole.read_bytes()
    cut.write_bytes(data[:int(len(data) * 0.6)])
    out = tmp_path / "b.txt"
    assert main(["track", str(cut), "--box", BOX, "-o", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    read = len(out.read_text().splitlines())
    assert read < FRAMES
    _one_line(captured.err, "warning", f"read {read} of the {FRAMES} frames", "cut short")


BRFCORE = [sys.executable, "-c", "import sys; from brfcore.cli import main; sys.exit(main())"]


def _brfcore(*argv):
    """`brfcore ARGV` in a process of its own."""
    return subprocess.Popen(BRFCORE + [str(a) for a in argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))


def _track(src, out, video):
    return _brfcore("track", src, "--box", BOX, "-o", out, "--video-out", video, "--quiet")


def _wait_for_lines(path, count, proc, timeout=120):
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if path.exists() and len(path.read_text().splitlines()) >= count:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"{path}: fewer than {count} lines after {timeout} s")


@pytest.fixture(scope="module")
def long_clip(tmp_path_factory, clip):
    """The clip, four times over, as a folder of frames."""
    return _folder(tmp_path_factory.mktemp("long") / "frames", list(clip) * 4)


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_run_finishes_its_files(tmp_path, long_clip, stop):
    """Ctrl-C used to be a KeyboardInterrupt traceback and lose every box."""
    import imageio.v3 as iio
    out, video = tmp_path / "b.txt", tmp_path / "v.mp4"
    proc = _track(long_clip, out, video)
    _wait_for_lines(Path(f"{out}.partial"), 3, proc)
    proc.send_signal(stop)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + stop, stderr
    done = len(out.read_text().splitlines())
    assert 3 <= done < 4 * FRAMES
    assert f"stopped by {stop.name} after {done} of {4 * FRAMES} frames" in stderr
    assert "Traceback" not in stderr and f"wrote {out}: {done} frames" in stdout
    assert iio.improps(video, plugin="pyav").shape[0] == done
    assert not Path(f"{out}.partial").exists() and not (tmp_path / "v.partial.mp4").exists()


def test_a_killed_run_leaves_its_lines_and_no_empty_video(tmp_path, long_clip):
    """SIGKILL cannot be caught: the lines written so far are in NAME.partial,
    and no 0-byte file is left under the video's name."""
    out, video = tmp_path / "b.txt", tmp_path / "v.mp4"
    proc = _track(long_clip, out, video)
    _wait_for_lines(Path(f"{out}.partial"), 2, proc)
    proc.kill()
    proc.communicate(timeout=60)
    assert len(Path(f"{out}.partial").read_text().splitlines()) >= 2
    assert not out.exists() and not video.exists()


def test_run_stops_cleanly_too(tmp_path, long_clip):
    """`brfcore run` (the vision system) shares the finish: SIGINT keeps its lines."""
    out = tmp_path / "r.jsonl"
    proc = _brfcore("run", long_clip, "--no-detect", "--box", BOX, "--hypotheses", "1",
                    "-o", out, "--quiet")
    _wait_for_lines(Path(f"{out}.partial"), 2, proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert len(out.read_text().splitlines()) >= 2 and "stopped by SIGINT" in stderr


# -- bench tracking's annotation files ---------------------------------------------------

def _sequence(root, gt_lines, frames="1,3"):
    seq = root / "seq"
    (seq / "imgs").mkdir(parents=True)
    (seq / "seq_frames.txt").write_text(frames + "\n")
    (seq / "seq_gt.txt").write_text("\n".join(gt_lines) + "\n")
    return seq


@pytest.mark.parametrize("gt, frames, message", [
    (["1,2,3,4", "5,6,x,8", "1,2,3,4"], "1,3", "seq_gt.txt:2: expected x,y,w,h"),
    (["1,2,3,4", "1,2,3,4", "1,2,3"], "1,3", "seq_gt.txt:3: expected x,y,w,h"),
    (["1,2,3,4", "1,2,3,4"], "1,3", "seq_gt.txt: 2 ground-truth rows for frames 1..3"),
    (["1,2,3,4"], "1;3", "seq_frames.txt:1: expected first,last"),
])
def test_a_bad_annotation_file_names_its_line(tmp_path, capsys, gt, frames, message):
    """It used to be `invalid literal for int()` or `operands could not be
    broadcast`, naming neither the file nor the line."""
    _sequence(tmp_path, gt, frames)
    assert main(["bench", "tracking", "--data", str(tmp_path), "--json"]) == 2
    _one_line(capsys.readouterr().err, "brfcore: error:", str(tmp_path / "seq"), message)


# -- detection of a large photo --------------------------------------------------------------

def test_detect_refuses_what_is_too_large(tmp_path, capsys):
    """At the detector's largest scale (1.2) a 3500 x 3500 image is a
    4200 x 4200 frame, above a core's 4096: refused, with the scale that fits."""
    Image.fromarray(np.zeros((3500, 3500), np.uint8)).save(tmp_path / "big.png")
    assert main(["detect", str(tmp_path / "big.png")]) == 2
    _one_line(capsys.readouterr().err, "is too large", "4200 x 4200", "--image-scale 0.97")
    from brfcore.apps.detect.detector import check_memory, default_detector
    with pytest.raises(ValueError, match="GiB of memory"):
        check_memory(default_detector(), [(2000, 3000)], limit=1 << 20)
