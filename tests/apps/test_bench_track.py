"""`brfcore bench tracking` on a tiny sequence in the MILTrack layout written
in tmp_path: the JSON holds every tracker's scores per sequence and their mean."""

import io
import json
from pathlib import Path

import numpy as np
import pytest

from brfcore.apps.track.bench import PEERS, TRACKERS, score

from helpers import synthetic_clip


def test_scores_of_known_boxes():
    gt = np.array([[10, 10, 20, 20], [0, 0, 0, 0], [10, 10, 20, 20], [10, 10, 20, 20]], float)
    boxes = np.array([[10, 10, 20, 20], [99, 99, 5, 5], [40, 10, 20, 20], [15, 10, 20, 20]])
    s = score(boxes, gt)                       # the unannotated row is not scored
    assert s["frames_scored"] == 3
    assert s["cle"] == pytest.approx((0 + 30 + 5) / 3, abs=1e-3)
    assert s["precision20"] == pytest.approx(2 / 3, abs=1e-4)
    assert s["coverage"] == pytest.approx(2 / 3, abs=1e-4)       # F = 0.75 at 5 px
    assert s["success50"] == pytest.approx(2 / 3, abs=1e-4)      # IoU 0.6 at 5 px


def _write_sequence(root, name, frames, truth):
    from skimage.io import imsave
    seq = root / name
    (seq / "imgs").mkdir(parents=True)
    first = 3
    for n, f in enumerate(frames):
        imsave(seq / "imgs" / f"img{first + n:05d}.png", f, check_contrast=False)
    (seq / f"{name}_frames.txt").write_text(f"{first},{first + len(frames) - 1}\n")
    rows = [",".join(f"{v:g}" for v in b) if n % 2 == 0 else "0,0,0,0"
            for n, b in enumerate(truth)]
    (seq / f"{name}_gt.txt").write_text("\n".join(rows) + "\n")
    for run in (1, 2):
        shifted = truth + [run, 0, 0, 0]
        (seq / f"{name}_MIL_TR00{run}.txt").write_text(
            "\n".join(",".join(f"{v:g}" for v in b) for b in shifted) + "\n")


def test_bench_tracking_json(tmp_path, capsys):
    from brfcore.cli import main
    clip, truth = synthetic_clip(5, (120, 160), [("astronaut", (40, 36), (40, 60))], seed=1)
    _write_sequence(tmp_path, "tiny", clip, truth[:, 0])
    assert main(["bench", "tracking", "--data", str(tmp_path), "--json", "--starts", "1",
                 "--jobs", "1"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["sequences"]) == {"tiny"} and doc["jobs"] == 1
    cv2_missing = bool(doc["missing"])
    ran = set(doc["sequences"]["tiny"])
    assert ran == (set(TRACKERS) - set(PEERS) if cv2_missing else set(TRACKERS))
    for tracker, row in doc["sequences"]["tiny"].items():
        assert set(row) >= {"cle", "precision20", "coverage", "fps"}
        assert 0 <= row["precision20"] <= 1 and 0 <= row["coverage"] <= 1
        assert doc["mean"][tracker]["precision20"] == row["precision20"]
    ours = doc["sequences"]["tiny"]["brfcore"]
    assert ours["cle"] < 5 and ours["precision20"] == 1.0 and ours["fps"] > 0
    published = doc["sequences"]["tiny"]["miltrack_published"]
    assert published["cle"] == pytest.approx(1.5) and published["fps"] is None
    if cv2_missing:
        assert "opencv-contrib-python-headless" in doc["missing"]["kcf"]
    assert main(["bench", "tracking", "--data", str(tmp_path / "none"), "--json"]) == 2


def test_bench_tracking_from_shifted_starts(tmp_path, capsys):
    """--starts N: every tracker from N first boxes (shifted by a pixel at most),
    the scores their means, each run's precision listed, the environment and the
    tracker's parameters recorded."""
    from brfcore.apps.track.bench import START_SHIFTS, run_benchmark
    from brfcore.cli import main
    clip, truth = synthetic_clip(5, (120, 160), [("astronaut", (40, 36), (40, 60))], seed=1)
    _write_sequence(tmp_path, "tiny", clip, truth[:, 0])
    assert main(["bench", "tracking", "--data", str(tmp_path), "--json", "--starts", "3",
                 "--jobs", "2", "--trackers", "brfcore", "miltrack_published"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["starts"] == [list(s) for s in START_SHIFTS[:3]] and doc["jobs"] == 2
    ours = doc["sequences"]["tiny"]["brfcore"]
    assert len(ours["precision20_starts"]) == 3
    assert ours["precision20"] == pytest.approx(np.mean(ours["precision20_starts"]), abs=1e-4)
    assert ours["cle"] < 5                    # a pixel's shift is not a loss
    assert "precision20_starts" not in doc["sequences"]["tiny"]["miltrack_published"]
    env = doc["environment"]
    assert set(env["versions"]) >= {"numpy", "scipy", "scikit-learn"}
    assert env["versions"]["numpy"] == np.__version__ and env["blas"]
    from brfcore.apps.track import TrackerConfig
    assert doc["brfcore_config"]["hypotheses"] == TrackerConfig().hypotheses
    assert set(doc["brfcore_config"]) == set(TrackerConfig.__dataclass_fields__)
    for bad in (0, len(START_SHIFTS) + 1, True):
        with pytest.raises(ValueError, match="starts"):
            run_benchmark(tmp_path, trackers=("brfcore",), starts=bad)
    # the default: every start
    assert main(["bench", "tracking", "--data", str(tmp_path), "--json",
                 "--trackers", "miltrack_published"]) == 0
    assert json.loads(capsys.readouterr().out)["starts"] == [list(s) for s in START_SHIFTS]


def test_bench_tracking_jobs_do_not_change_the_scores(tmp_path):
    """Each run done with two processes at a time scores exactly as with one,
    run by run, and the benchmark's rows are the means of their own runs; a
    failed run stops the queue; a wrong number of jobs is refused."""
    from brfcore.apps.track.bench import START_SHIFTS, Run, do_runs, run_benchmark
    from brfcore.apps.track import TrackerConfig
    clip, truth = synthetic_clip(5, (120, 160), [("astronaut", (40, 36), (40, 60))], seed=1)
    _write_sequence(tmp_path, "tiny", clip, truth[:, 0])
    _write_sequence(tmp_path, "other", clip[::-1], truth[::-1, 0])
    try:
        import cv2
        cv2.legacy.TrackerMOSSE_create
        trackers = ("brfcore", "mosse")
    except (ImportError, AttributeError):
        trackers = ("brfcore",)
    runs = [Run(t, str(tmp_path / name), None, shift, "model", TrackerConfig())
            for name in ("tiny", "other") for t in trackers for shift in START_SHIFTS[:2]]
    one = [scores for scores, _ in do_runs(runs, 1, io.StringIO())]
    assert len({s["cle"] for s in one}) > len(one) // 2     # the runs are told apart
    assert [scores for scores, _ in do_runs(runs, 2, io.StringIO())] == one
    doc = run_benchmark(tmp_path, trackers=trackers, starts=2, jobs=2, log=io.StringIO())
    for tracker, folder in {(r.tracker, r.folder) for r in runs}:
        own = [s["cle"] for r, s in zip(runs, one) if (r.tracker, r.folder) == (tracker, folder)]
        row = doc["sequences"][Path(folder).name][tracker]
        assert row["cle"] == pytest.approx(np.mean(own), abs=1e-4)
    with pytest.raises(OSError):
        do_runs([runs[0]._replace(folder=str(tmp_path / "none"))] + runs, 2, io.StringIO())
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="jobs"):
            run_benchmark(tmp_path, trackers=("brfcore",), jobs=bad)
