"""Tracking benchmark on sequences in the MILTrack layout (supplementary §3.2, Tables 2-3).

For each sequence folder S/ of DIR (../shared/data/README.md):
`imgs/imgNNNNN.png`, `S_frames.txt` (first,last), `S_gt.txt` (x,y,w,h per
frame first..last, `0,0,0,0` where not annotated), `S_MIL_TR00n.txt` (the
published MILTrack runs). Every tracker starts from the ground-truth box of
frame `first` and runs through frame `last`.

Trackers: "brfcore" (brfcore.apps.track's Tracker on the driver, backend
"model" by default), OpenCV's "mil", "kcf", "csrt" and "mosse"
(opencv-contrib-python-headless, a dependency: reported under "missing"
if it is not installed), and "miltrack_published" (the stored runs, each
scored, the scores averaged over the runs; no fps: they were not run here).

Scores, over the annotated frames only (rows not 0,0,0,0), the first frame
included (every tracker gets it right):

    cle          centre location error: mean distance between box centres (pixels)
    precision20  share of the frames with a centre error <= 20 pixels
    coverage     share of the frames where the box overlaps the truth with an
                 F-measure 2|A n B| / (|A| + |B|) >= 0.33: the paper's coverage
                 (§3.2, "0.33 F measure threshold"); 1.0 = never lost
    success50    share of the frames with PASCAL overlap |A n B| / |A u B| >= 0.5
    fps          frames / seconds spent in the tracker's own calls (images
                 decoded beforehand); brfcore's includes the golden model of
                 the core in Python (numpy), not the FPGA's rate

"mean" is the plain mean of each score over the sequences.

Starts (`starts`, default 9: every box within a pixel of the first frame's
ground truth). Every tracker runs from the ground-truth box of the first
frame shifted by each of the first N of START_SHIFTS (whole pixels, at most
one in x and y: a smaller error than any annotator's; (0, 0) first); a
sequence's scores are the means over the N runs, and "precision20_starts"
lists each run's precision. starts = 1 is the one-pass evaluation of the
MILTrack and OTB papers. Why more: the classification tracker is a feedback
loop, and a change far below anything visible (a pixel of the start, the
last bits of the BLAS kernel's products) can change a whole sequence; the
starts measure the spread, for every tracker alike.
"environment" records what decides the last bits: the BLAS kernel and the
libraries' versions; "brfcore_config" the tracker's parameters
(TrackerConfig) it ran with.

Jobs (`jobs`, default one per CPU, logical ones included): the runs (a
tracker, a sequence, a start) are done by that many processes at a time, the
longest first, each run in a new process on one thread (BLAS and OpenCV
limited to one). So the scores do not depend on the jobs or the order, not
even MIL's: OpenCV's MIL draws random samples from a state that carries over
from run to run within a process (cv2.setRNGSeed does not reset it; on
Python 3.10 the processes are reused and MIL's scores vary). The fps depend
on the jobs a little: a run shares the memory and the clock with the others
running beside it (`jobs` = 1 for fps alone); "jobs" records the number used.
"""

import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..media import find_sequences, load_annotations, load_sequence
from .tracker import Tracker, TrackerConfig, box_centres

__all__ = ["TRACKERS", "PEERS", "START_SHIFTS", "score", "run_benchmark", "Run", "do_runs",
           "default_jobs", "opencv_tracker", "environment"]

PEERS = ("mil", "kcf", "csrt", "mosse")
TRACKERS = ("brfcore",) + PEERS + ("miltrack_published",)
METRICS = ("cle", "precision20", "coverage", "success50", "fps")
START_SHIFTS = ((0, 0), (1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1))
MISSING_OPENCV = ("opencv-contrib-python-headless is not installed (the MIL, KCF, CSRT and "
                  "MOSSE trackers; a dependency of brfcore): pip install "
                  "opencv-contrib-python-headless")


def score(boxes, gt):
    """{"cle", "precision20", "coverage", "success50"} of boxes (F, 4) against gt (F, 4)."""
    boxes, gt = np.asarray(boxes, float)[:len(gt)], np.asarray(gt, float)
    if len(boxes) != len(gt):
        raise ValueError(f"{len(boxes)} boxes for {len(gt)} ground-truth rows")
    annotated = ~(gt == 0).all(axis=1)
    b, g = boxes[annotated], gt[annotated]
    err = np.hypot(*(box_centres(b) - box_centres(g)).T)
    lo, hi = np.maximum(b[:, :2], g[:, :2]), np.minimum(b[:, :2] + b[:, 2:], g[:, :2] + g[:, 2:])
    inter = np.clip(hi - lo, 0, None).prod(axis=1)
    areas = b[:, 2:].prod(axis=1) + g[:, 2:].prod(axis=1)
    return {"cle": round(float(err.mean()), 3),
            "precision20": round(float((err <= 20).mean()), 4),
            "coverage": round(float((2 * inter / areas >= 0.33).mean()), 4),
            "success50": round(float((inter / (areas - inter) >= 0.5).mean()), 4),
            "frames_scored": int(annotated.sum())}


def opencv_tracker(name):
    """A new OpenCV tracker by short name; ImportError without opencv-contrib."""
    import cv2
    make = {"mil": lambda: cv2.TrackerMIL_create(), "kcf": lambda: cv2.TrackerKCF_create(),
            "csrt": lambda: cv2.TrackerCSRT_create(),
            "mosse": lambda: cv2.legacy.TrackerMOSSE_create()}
    return make[name]()


def _run_opencv(name, frames, box):
    """Boxes (F, 4) and seconds; a failed update keeps the last box. One thread,
    as brfcore's run."""
    import cv2
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        return _opencv_boxes(opencv_tracker(name), frames, box)
    finally:
        cv2.setNumThreads(threads)


def _opencv_boxes(tracker, frames, box):
    colour = [np.repeat(f[:, :, None], 3, axis=2) for f in frames]
    box = tuple(int(round(v)) for v in box)
    out, seconds = [np.array(box, float)], 0.0
    start = time.perf_counter()
    tracker.init(colour[0], box)
    seconds += time.perf_counter() - start
    for frame in colour[1:]:
        start = time.perf_counter()
        ok, got = tracker.update(frame)
        seconds += time.perf_counter() - start
        out.append(np.array(got, float) if ok else out[-1])
    return np.array(out), seconds


def _run_brfcore(frames, box, backend, config):
    from threadpoolctl import threadpool_limits
    with threadpool_limits(1):
        start = time.perf_counter()
        tracker = Tracker([box], backend=backend, config=config)
        out = [tracker.start(frames[0])[0]]
        out += [tracker.update(f)[0] for f in frames[1:]]
        seconds = time.perf_counter() - start
    return np.array(out), seconds


def _mean(rows):
    keys = [k for k in METRICS if all(r.get(k) is not None for r in rows)]
    return {k: round(float(np.mean([r[k] for r in rows])), 4) for k in keys} | \
           {k: None for k in METRICS if k not in keys}


def environment():
    """What decides a run's last bits: the BLAS kernel and the libraries' versions."""
    from importlib.metadata import PackageNotFoundError, version
    from threadpoolctl import threadpool_info
    blas = [{k: lib.get(k) for k in ("internal_api", "architecture", "version")}
            for lib in threadpool_info() if lib.get("user_api") == "blas"]
    versions = {}
    for name in ("numpy", "scipy", "scikit-learn", "opencv-contrib-python-headless"):
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = None
    return {"blas": blas, "versions": versions}


class Run(NamedTuple):
    """One run of the benchmark: a tracker on a sequence from one start."""
    tracker: str
    folder: str
    max_frames: int | None
    shift: tuple
    backend: str
    config: TrackerConfig


def _do_run(run):
    """(scores, seconds in the tracker) of a Run. Top-level: a worker does it."""
    seq = load_sequence(run.folder, run.max_frames)
    frames, gt = seq["frames"], seq["gt"]
    box = gt[0] + [run.shift[0], run.shift[1], 0, 0]
    if run.tracker == "brfcore":
        boxes, seconds = _run_brfcore(frames, box, run.backend, run.config)
    else:
        boxes, seconds = _run_opencv(run.tracker, frames, box)
    return score(boxes, gt), seconds


def do_runs(runs, jobs, log=sys.stderr):
    """[(scores, seconds)] of each Run, `jobs` at a time, each in a new process:
    OpenCV's MIL keeps a random state from one run to the next in a process
    (Python 3.10 reuses the processes: MIL's runs then depend on the order).
    A failed run stops the queue; the runs under way finish, none starts."""
    results = [None] * len(runs)
    fresh = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
    spawn = multiprocessing.get_context("spawn")         # no BLAS threads forked
    pool = ProcessPoolExecutor(jobs, mp_context=spawn, **fresh)
    try:
        pending = {pool.submit(_do_run, run): n for n, run in enumerate(runs)}
        for count, future in enumerate(as_completed(pending), 1):
            n = pending[future]
            results[n] = future.result()
            scores, run = results[n][0], runs[n]
            print(f"bench tracking: [{count}/{len(runs)}] {Path(run.folder).name} {run.tracker} "
                  f"from {tuple(run.shift)}: precision20 {scores['precision20']}, "
                  f"cle {scores['cle']}", file=log, flush=True)
    finally:
        pool.shutdown(cancel_futures=True)
    return results


def _combine(results, n_frames):
    """A tracker's row of one sequence from its runs [(scores, seconds)], one a start."""
    rows = [r for r, _ in results]
    row = _mean(rows) | {"fps": round(n_frames * len(results) / sum(s for _, s in results), 2)}
    if len(results) > 1:
        row["precision20_starts"] = [r["precision20"] for r in rows]
    row["frames_scored"] = rows[0]["frames_scored"]
    return row


def default_jobs():
    """The processes `run_benchmark` uses by default: one per CPU this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def run_benchmark(data, *, trackers=TRACKERS, sequences=None, max_frames=None,
                  backend="model", starts=len(START_SHIFTS), jobs=None, log=sys.stderr):
    """The benchmark's JSON document (see the module docstring)."""
    begin = time.perf_counter()
    if isinstance(starts, bool) or not isinstance(starts, int) or \
            not 1 <= starts <= len(START_SHIFTS):
        raise ValueError(f"starts = {starts!r} is out of range: allowed 1..{len(START_SHIFTS)}")
    jobs = default_jobs() if jobs is None else jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs = {jobs!r} is out of range: allowed 1 or more processes")
    shifts = START_SHIFTS[:starts]
    config = TrackerConfig()                     # brfcore's parameters, run and recorded
    unknown = [t for t in trackers if t not in TRACKERS]
    if unknown:
        raise ValueError(f"unknown trackers {unknown}: allowed {', '.join(TRACKERS)}")
    folders = find_sequences(data)
    if sequences:
        names = {f.name for f in folders}
        missing = [s for s in sequences if s not in names]
        if missing:
            raise ValueError(f"no sequence {missing} in {data}: found {sorted(names)}")
        folders = [f for f in folders if f.name in sequences]
    annotations = [load_annotations(f, max_frames) for f in folders]   # bad folders fail here
    doc = {"sequences": {}, "mean": {}, "missing": {}}
    if any(t in PEERS for t in trackers):
        try:
            import cv2  # noqa: F401
            cv2.legacy.TrackerMOSSE_create
        except (ImportError, AttributeError):
            for t in trackers:
                if t in PEERS:
                    doc["missing"][t] = MISSING_OPENCV
            print(f"bench tracking: {MISSING_OPENCV}", file=log)
    running = [t for t in trackers if t != "miltrack_published" and t not in doc["missing"]]

    def run_of(tracker, folder, shift):
        return Run(tracker, str(folder), max_frames, shift, backend, config)
    runs = [run_of(t, f, shift) for f in folders for t in running for shift in shifts]
    # the longest first (brfcore's, the long sequences first), so none is left running alone
    length = {str(f): len(a["gt"]) for f, a in zip(folders, annotations)}
    runs.sort(key=lambda r: (r.tracker != "brfcore", -length[r.folder]))
    jobs = max(1, min(jobs, len(runs)))
    results = dict(zip(runs, do_runs(runs, jobs, log)))
    for folder, seq in zip(folders, annotations):
        name, rows = seq["name"], {}
        for t in trackers:
            if t == "miltrack_published":
                if not seq["published"]:
                    doc["missing"].setdefault(t, f"no {name}_MIL_TR*.txt")
                    continue
                scored = [score(p, seq["gt"]) for p in seq["published"]]
                rows[t] = _mean(scored) | {"fps": None, "runs": len(scored)}
            elif t in running:
                mine = [results[run_of(t, folder, shift)] for shift in shifts]
                rows[t] = _combine(mine, len(seq["gt"]))
                spread = rows[t].get("precision20_starts")
                print(f"bench tracking: {name} {t}: precision20 {rows[t]['precision20']}"
                      f"{f' (starts {spread})' if spread else ''}, cle {rows[t]['cle']}, "
                      f"{rows[t]['fps']} fps", file=log, flush=True)
        doc["sequences"][name] = rows
    for t in trackers:
        rows = [r[t] for r in doc["sequences"].values() if t in r]
        if rows:
            doc["mean"][t] = _mean(rows)
    doc["max_frames"] = max_frames
    doc["backend"] = backend
    doc["starts"] = [list(v) for v in shifts]
    doc["jobs"] = jobs
    doc["environment"] = environment()
    if "brfcore" in trackers:
        doc["brfcore_config"] = asdict(config)
    doc["runtime_s"] = round(time.perf_counter() - begin, 1)
    return doc
