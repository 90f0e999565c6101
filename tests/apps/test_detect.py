"""Multi-scale detection through the host driver (model.detect), its scoring
by the paper's centre criterion, the detector file, the commands and the
benchmark on a tiny MILTrack-layout folder. No test reads ../shared/data."""

import json

import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.apps.detect import (Detector, average_precision, centre_hits, default_detector,
                                  detect, margins, non_maximum_suppression, precision_recall,
                                  scale_plan, train_detector)
from brfcore.model.images import bundled_image
from brfcore.model.pool import sliding_windows

from helpers import learned_dictionary

# the astronaut's face (rows, columns inclusive), as scikit-image's LBP cascade finds it
ASTRONAUT_FACE = np.array([[71, 177, 155, 261]])


@pytest.fixture(scope="module")
def astronaut():
    return bundled_image("astronaut")


@pytest.fixture(scope="module")
def bundled():
    return default_detector()


def test_sliding_windows_cover_the_frame_every_step():
    rects = sliding_windows((40, 50), 16, 8)
    assert rects.shape == (4 * 5, 4) and rects.dtype == np.int64
    assert rects[0].tolist() == [0, 0, 15, 15] and rects[-1].tolist() == [24, 32, 39, 47]
    assert ((rects[:, 2] - rects[:, 0] == 15) & (rects[:, 3] - rects[:, 1] == 15)).all()
    assert sliding_windows((10, 10), 16, 8).shape == (0, 4)


def test_non_maximum_suppression_keeps_the_best_of_each_cluster():
    rects = [[0, 0, 9, 9], [1, 1, 10, 10], [30, 30, 39, 39], [2, 2, 5, 5], [0, 6, 9, 15]]
    scores = [0.5, 0.9, 0.3, 0.95, 0.1]
    # [3] lies inside [1] and [0]: dropped by the better [3] goes first; it drops [1] and [0]
    # (their overlap with it is all of the smaller box); [4] overlaps [0] by 4/10 only
    assert non_maximum_suppression(rects, scores, 0.3) == [3, 2, 4]
    assert non_maximum_suppression(rects, scores, 1.0) == [3, 1, 0, 2, 4]
    assert non_maximum_suppression(np.zeros((0, 4)), [], 0.3) == []


def test_centre_criterion_and_precision_recall():
    truths = np.array([[10, 10, 29, 29]])
    dets = np.array([[12, 12, 27, 27],        # centre inside, holds the true centre
                     [0, 0, 40, 60],          # centre (20, 30) outside, holds it
                     [50, 50, 60, 60]])       # neither
    correct, found = centre_hits(dets, truths)
    assert correct.tolist() == [True, False, False] and found.tolist() == [True]
    assert centre_hits(dets[2:], truths)[1].tolist() == [False]
    # two images: scores rank a false detection above the second face
    curve = precision_recall([(dets, [0.9, 0.5, 0.8], truths),
                              (np.array([[0, 0, 9, 9]]), [0.7], np.array([[0, 0, 9, 9]])),
                              (np.zeros((0, 4)), [], np.array([[5, 5, 8, 8]]))])
    assert curve["thresholds"].tolist() == [0.9, 0.8, 0.7, 0.5]
    assert curve["precision"].tolist() == [1.0, 0.5, 2 / 3, 0.5]
    assert curve["recall"].tolist() == [1 / 3, 1 / 3, 2 / 3, 2 / 3]
    assert curve["average_precision"] == pytest.approx(1 / 3 * 1.0 + 1 / 3 * 2 / 3)
    assert curve["objects"] == 3 and curve["detections"] == 4
    assert average_precision([], []) == 0.0


def test_detector_file_round_trip(bundled, tmp_path):
    path = tmp_path / "d.json"
    bundled.save(path)
    again = Detector.load(path)
    assert again.to_json() == bundled.to_json() and again.meta == bundled.meta
    assert (np.asarray(again.classifier.coefs) == np.asarray(bundled.classifier.coefs)).all()
    assert again.scales == (1.2, 1.0, 0.8, 0.6) and again.step == 8 and again.window == 32
    (tmp_path / "bad.json").write_text(json.dumps({"format": "brfcore-dictionary"}))
    with pytest.raises(ValueError, match="not a detector file"):
        Detector.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="scales"):
        Detector(bundled.dictionary, bundled.classifier, 1.0, scales=())


def test_scale_plan_frames_and_windows(bundled):
    plan = scale_plan((240, 320), bundled, image_scale=0.5)
    assert plan.frames == [(144, 192), (120, 160), (96, 128), (72, 96)]
    assert all((r[:, 2] - r[:, 0] == 31).all() for r in plan.requests)
    assert len(plan.requests[1]) == len(sliding_windows((120, 160), 32, 8))
    # a window of a frame at scale s is window / (0.5 s) input pixels
    assert plan.boxes[3][0].tolist() == pytest.approx([0, 0, 32 / 0.3 - 1, 32 / 0.3 - 1])
    one = scale_plan((240, 320), bundled, image_scale=0.5, mode="windows")
    assert one.frames == [(120, 160)] and len(one.requests) == 1
    sides = sorted(set((one.requests[0][:, 2] - one.requests[0][:, 0] + 1).tolist()))
    assert sides == [27, 32, 40, 53]


def test_windows_mode_margin_is_area_normalized(bundled, astronaut):
    """An FV a times larger (a window a times the area) gets the same margin;
    and detect() in mode "windows" normalizes each window by its own area:
    its 32-pixel windows (scale 1, area 1) score as mode "frames" scores its
    scale-1 frame (the same frame), its 53-pixel ones by their area."""
    rng = np.random.default_rng(0)
    fv = rng.integers(0, 120, (5, bundled.classifier.coefs.shape[1]))
    lk = bundled.classifier.likelihoods(fv)
    lk4 = bundled.classifier.likelihoods(4 * fv)
    assert margins(bundled, lk4, np.full(5, 4.0)) == pytest.approx(margins(bundled, lk))
    image = astronaut[::4, ::4]                                   # 128 x 128
    core = bundled.open("model", bundled.core_params([(160, 160)]))
    (w_score, w_boxes, w_scales, _), (f_score, f_boxes, f_scales, _) = [
        detect(core, bundled, image, mode=mode, threshold=-np.inf, nms=False,
               return_windows=True)[1] for mode in ("windows", "frames")]
    assert np.array_equal(w_boxes[w_scales == 1.0], f_boxes[f_scales == 1.0])
    assert w_score[w_scales == 1.0] == pytest.approx(f_score[f_scales == 1.0])
    plan = scale_plan(image.shape, bundled, mode="windows")
    raw = margins(bundled, core.process([image], plan.requests)[0].likelihoods)
    zero = margins(bundled, bundled.classifier.likelihoods(np.zeros((1, fv.shape[1]))))[0]
    large = w_scales == 0.6                                       # 53-pixel windows
    assert large.sum() == len(sliding_windows((128, 128), 53, 13))
    assert w_score[large] == pytest.approx((raw[large] - zero) * (32 / 53) ** 2 + zero)
    assert not np.allclose(w_score[large], raw[large])


def test_bundled_detector_finds_the_astronaut(bundled, astronaut):
    """Her face is found by a detection that is correct (centre criterion
    both ways), among few: the windows are 4 scales x hundreds of positions."""
    core = bundled.open("model", bundled.core_params([(620, 620)]))
    found = detect(core, bundled, astronaut, image_scale=0.5)
    assert 1 <= len(found) <= 10 and (np.diff(found.scores) <= 0).all()
    assert (found.scores >= bundled.threshold).all()
    correct, _ = centre_hits(found.boxes, ASTRONAUT_FACE)
    both = [n for n in np.flatnonzero(correct) if centre_hits(found.boxes[n:n + 1],
                                                              ASTRONAUT_FACE)[1][0]]
    assert both, (found.boxes, found.scores)
    everything = detect(core, bundled, astronaut, image_scale=0.5, threshold=-np.inf,
                        nms=False)
    assert len(everything) == sum(len(r) for r in scale_plan(
        astronaut.shape, bundled, image_scale=0.5).requests) > 20 * len(found)


def test_training_finds_the_face():
    """train_detector (reduced: fewer copies and crops, three small negative
    images) gives a detector whose best window in the astronaut is her face."""
    from brfcore.model import default_dictionary
    params = CoreParams(num_classes=2)
    detector, report = train_detector(default_dictionary(), params, copies=6, crops=400,
                                      negatives=("coins", "page", "brick"), hard_rounds=1,
                                      hard_per_image=40)
    assert report["positives"] == 600 and report["hard_negatives"][0] > 0
    assert report["accuracy_quantized"] > 0.9
    face = bundled_image("astronaut")[40:200, 150:290]          # the face and around it
    core = detector.open("model", detector.core_params([(200, 200)]))
    found = detect(core, detector, face, image_scale=0.5, threshold=-np.inf)
    truth = ASTRONAUT_FACE - [40, 150, 40, 150]
    correct, seen = centre_hits(found.boxes[:1], truth)
    assert correct[0] and seen[0], (found.boxes[:3], found.scores[:3])


def test_simulated_core_gives_the_same_detections():
    """A reduced detector (K = 8, 12 x 12 windows, two scales) on a real
    32 x 24 frame: the Amaranth simulation of the whole core finds exactly
    the model's boxes and margins."""
    params = CoreParams(max_width=32, max_height=24, num_fields=8, num_classes=2,
                        max_quadrant=8, band_lines=18, mem_burst=4, mem_pending=2,
                        request_depth=64)
    dictionary = learned_dictionary(params)
    detector, _ = train_detector(dictionary, params, window=12, scales=(1.0, 0.75), step=4,
                                 copies=4, crops=100, negatives=("coins",), hard_rounds=0)
    image = bundled_image("astronaut")[60:180, 170:330][::5, ::5]     # 24 x 32, the face
    answers = {}
    for backend in ("model", "amaranth"):
        core = detector.open(backend, params)
        answers[backend] = detect(core, detector, image, threshold=-np.inf, nms=False)
    model, hardware = answers["model"], answers["amaranth"]
    assert len(model) == len(sliding_windows((24, 32), 12, 4)) + \
        len(sliding_windows((18, 24), 12, 4))
    assert np.array_equal(model.boxes, hardware.boxes)
    assert np.array_equal(model.scores, hardware.scores)
    assert np.ptp(model.scores) > 0


def test_detect_command(tmp_path, capsys):
    from brfcore.cli import main
    out = tmp_path / "faces.png"
    assert main(["detect", "astronaut", "--image-scale", "0.5", "--out", str(out),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    boxes = np.array([[d["r0"], d["c0"], d["r1"], d["c1"]] for d in doc["detections"]])
    correct = centre_hits(boxes, ASTRONAUT_FACE)[0]
    assert any(correct[n] and centre_hits(boxes[n:n + 1], ASTRONAUT_FACE)[1][0]
               for n in range(len(boxes)))
    assert [d["score"] for d in doc["detections"]] == sorted(
        (d["score"] for d in doc["detections"]), reverse=True)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["detect", "astronaut", "--detector", str(tmp_path / "none.json")]) == 2


def test_train_detector_command(tmp_path, capsys):
    from brfcore.cli import main
    path = tmp_path / "d.json"
    assert main(["train-detector", "-o", str(path), "--fields", "100", "--copies", "2",
                 "--crops", "100", "--hard-rounds", "0"]) == 0
    assert "wrote" in capsys.readouterr().out
    detector = Detector.load(path)
    assert detector.meta["copies"] == 2 and detector.meta["positives"] == 200


def _miltrack(root, name, frames, boxes, first=3):
    """A sequence in the MILTrack layout: frame numbers from `first`, rows of
    x,y,w,h with 0,0,0,0 for unannotated frames."""
    from PIL import Image
    seq = root / name
    (seq / "imgs").mkdir(parents=True)
    for n, frame in enumerate(frames):
        Image.fromarray(frame).save(seq / "imgs" / f"img{first + n:05d}.png")
    (seq / f"{name}_frames.txt").write_text(f"{first},{first + len(frames) - 1}\n")
    (seq / f"{name}_gt.txt").write_text("".join(f"{x},{y},{w},{h}\n" for x, y, w, h in boxes))


def test_bench_detect_on_a_tiny_sequence(tmp_path, astronaut, capsys):
    """Three frames of a face (two annotated), ours and the cascade, JSON and plot."""
    from brfcore.apps.detect.bench import read_sequence
    from brfcore.cli import main
    face = astronaut[20:260, 100:420]                             # 240 x 320, face inside
    frames = [face, face[:, ::-1].copy(), face]
    r0, c0, r1, c1 = (ASTRONAUT_FACE[0] - [20, 100, 20, 100]).tolist()
    x, y, w, h = c0, r0, c1 - c0 + 1, r1 - r0 + 1
    _miltrack(tmp_path / "data", "face", frames,
              [(x, y, w, h), (0, 0, 0, 0), (x, y, w, h)])
    items = read_sequence(tmp_path / "data", "face")
    assert [n for n, _, _ in items] == [3, 5]
    assert items[0][2].tolist() == [[r0, c0, r1, c1]] and (items[1][1] == face).all()
    plot = tmp_path / "pr.png"
    assert main(["bench", "detect", "--data", str(tmp_path / "data"), "--sequences", "face",
                 "--plot", str(plot), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for who in ("brfcore", "cascade"):
        row = doc["sequences"]["face"][who]
        assert set(row) >= {"precision", "recall", "ap", "fps", "frames", "objects"}
        assert row["frames"] == 2 and row["objects"] == 2 and row["fps"] > 0
        assert doc["overall"][who] == row
    assert doc["sequences"]["face"]["brfcore"]["recall"] == 1.0
    # the face is found in both frames; the bundled detector ranks one window of
    # her white suit above it (margin 1.00 to 0.90), so AP is 0.5 here
    assert doc["sequences"]["face"]["brfcore"]["ap"] >= 0.5
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["bench", "detect", "--data", str(tmp_path)]) == 2     # no sequence there
