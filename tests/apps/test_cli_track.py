"""`brfcore track` on a video file: a short synthetic .mp4 (a textured square
moving over a textured background) read through imageio's PyAV plugin, the
boxes following the known motion, the annotated video (--video-out), and the
errors for files that are no video."""

import numpy as np
import pytest

FRAMES, HEIGHT, WIDTH = 20, 120, 160
SIDE = 32                                   # the target's box
START = (30, 40)                            # its top-left corner (row, column) on frame 0
STEP = (1.0, 2.0)                           # pixels per frame (down, right)


def _texture(name, shape, at=(100, 100)):
    import skimage.data
    from skimage.transform import resize
    from brfcore.model.images import to_grey
    image = to_grey(getattr(skimage.data, name)())
    crop = image[at[0]:at[0] + 2 * shape[0], at[1]:at[1] + 2 * shape[1]]
    return np.clip(np.round(resize(crop, shape, anti_aliasing=True, preserve_range=True)),
                   0, 255).astype(np.uint8)


def moving_square():
    """FRAMES grey frames and the true boxes (FRAMES, 4) as x, y, w, h: the
    astronaut's texture moving by STEP over skimage's grass, which pans slowly."""
    background = _texture("grass", (HEIGHT + FRAMES, WIDTH + FRAMES), at=(0, 0))
    patch = _texture("astronaut", (SIDE, SIDE))
    frames, truth = [], []
    for f in range(FRAMES):
        frame = background[f // 2:f // 2 + HEIGHT, f // 2:f // 2 + WIDTH].copy()
        r, c = (int(round(START[i] + f * STEP[i])) for i in (0, 1))
        frame[r:r + SIDE, c:c + SIDE] = patch
        frames.append(frame)
        truth.append([c, r, SIDE, SIDE])
    return frames, np.array(truth, float)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """The clip written as H.264 in an .mp4 (grey as RGB), and its true boxes."""
    import imageio.v3 as iio
    frames, truth = moving_square()
    path = tmp_path_factory.mktemp("video") / "square.mp4"
    iio.imwrite(path, np.stack([np.repeat(f[:, :, None], 3, axis=2) for f in frames]),
                plugin="pyav", codec="libx264", fps=10)
    return path, frames, truth


def _centre_error(boxes, truth):
    c = boxes[:, :2] + boxes[:, 2:] / 2
    t = truth[:, :2] + truth[:, 2:] / 2
    return np.hypot(*(c - t).T)


def test_read_frames_of_a_video(clip):
    from brfcore.apps.media import read_frames, source_fps
    path, frames, _ = clip
    count, read = read_frames(path)
    read = list(read)
    assert count == len(read) == FRAMES
    assert all(f.shape == (HEIGHT, WIDTH) and f.dtype == np.uint8 for f in read)
    # lossy, but the same picture: mean absolute difference of a few grey levels
    assert max(np.abs(a.astype(int) - b).mean() for a, b in zip(read, frames)) < 8
    assert source_fps(path) == 10


def test_track_a_video_writes_boxes_and_an_annotated_video(clip, tmp_path, capsys):
    import imageio.v3 as iio
    from brfcore.cli import main
    from brfcore.apps.media import read_frames, source_fps
    path, _, truth = clip
    x, y, w, h = truth[0]
    out, video = tmp_path / "boxes.txt", tmp_path / "annotated.mp4"
    assert main(["track", str(path), "--box", f"{x},{y},{w},{h}", "-o", str(out),
                 "--video-out", str(video)]) == 0
    boxes = np.loadtxt(out, delimiter=",")
    assert boxes.shape == (FRAMES, 4)
    err = _centre_error(boxes, truth)
    assert err.max() < 6 and err.mean() < 3, err.round(1)
    # the target moved 19 x (1, 2) pixels: a box that stayed put would be far off
    assert _centre_error(np.repeat(boxes[:1], FRAMES, 0), truth).max() > 40
    assert f"{FRAMES}/{FRAMES} frames" in capsys.readouterr().err
    props = iio.improps(video, plugin="pyav")
    assert props.shape == (FRAMES, HEIGHT, WIDTH, 3)
    annotated = list(iio.imiter(video, plugin="pyav"))
    assert len(annotated) == FRAMES
    # the box is drawn in red (the source is grey: R = G) on the top edge of the
    # last frame's box, and nowhere far from it (4:2:0 video blurs the colour)
    bx, by, bw, _ = np.round(boxes[-1]).astype(int)
    redness = annotated[-1][..., 0].astype(int) - annotated[-1][..., 1]
    assert redness[by, bx + 2:bx + bw - 2].mean() > 20, redness[by, bx:bx + bw]
    assert np.abs(redness[:by - 6]).mean() < 3 and np.abs(redness[by + bw + 6:]).mean() < 3
    # --max-frames and --fps reach the video; Matroska stores no frame count
    # (improps says 0), read_frames counts the packets
    mkv = tmp_path / "short.mkv"
    assert main(["track", str(path), "--box", f"{x},{y},{w},{h}", "-o", str(out),
                 "--video-out", str(mkv), "--fps", "5", "--max-frames", "4", "--quiet"]) == 0
    assert iio.improps(mkv, plugin="pyav").shape == (0, HEIGHT, WIDTH, 3)
    count, frames = read_frames(mkv)
    assert count == len(list(frames)) == 4 and source_fps(mkv) == 5
    assert np.loadtxt(out, delimiter=",").shape == (4, 4)


def test_annotated_video_of_odd_frames_is_padded(tmp_path):
    import imageio.v3 as iio
    from brfcore.apps.media import DEFAULT_FPS, VideoWriter, source_fps
    assert source_fps(tmp_path) == DEFAULT_FPS                   # a folder of frames
    with VideoWriter(tmp_path / "odd.mp4", fps=12) as video:
        for n in range(3):
            video.write(np.full((15, 21, 3), 40 * n, np.uint8))
    assert video.frames == 3
    assert iio.improps(tmp_path / "odd.mp4", plugin="pyav").shape == (3, 16, 22, 3)
    with pytest.raises(ValueError, match="allowed a video name ending in"):
        VideoWriter(tmp_path / "boxes.gif")
    with pytest.raises(ValueError, match="fps"):
        VideoWriter(tmp_path / "a.mp4", fps=0)


@pytest.mark.parametrize("name, content", [("notes.mp4", b"not a video\n" * 50),
                                           ("notes.txt", b"x,y,w,h\n"),
                                           ("empty.avi", b"")])
def test_a_file_that_is_no_video_is_a_clear_error(tmp_path, capsys, name, content):
    from brfcore.cli import main
    path = tmp_path / name
    path.write_bytes(content)
    assert main(["track", str(path), "--box", "1,1,8,8", "-o", str(tmp_path / "b.txt")]) == 2
    err = capsys.readouterr().err
    assert f"cannot read {path} as a video" in err and "a folder of frames" in err, err
    assert not (tmp_path / "b.txt").exists()


def test_video_out_needs_a_video_name(clip, tmp_path, capsys):
    from brfcore.cli import main
    path, _, truth = clip
    assert main(["track", str(path), "--box", "40,30,32,32", "-o", str(tmp_path / "b.txt"),
                 "--video-out", str(tmp_path / "a.gif")]) == 2
    assert "allowed a video name ending in" in capsys.readouterr().err
    assert not (tmp_path / "b.txt").exists()
