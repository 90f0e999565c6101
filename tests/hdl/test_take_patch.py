"""Line buffers and patch window against model.video, well-formed or not."""

import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.hdl.take_patch import TakePatch
from brfcore.model.video import VideoError, frame_events
from brfcore.sim.cases import run_case, take_patch_case

from helpers import assert_matches

SMALL = CoreParams(max_width=40, max_height=24)


def _frame(rng, h, w):
    return rng.integers(0, 256, (h, w))


def _run(params, events, **kw):
    case = take_patch_case(params, events, **kw)
    result = run_case(case, TakePatch(params), "amaranth")
    assert_matches(case, result)
    return case, result


def test_frames_back_to_back_of_different_sizes(camera):
    rng = np.random.default_rng(1)
    frames = [camera[100:110, 200:230], _frame(rng, 4, 4), _frame(rng, 24, 40),
              _frame(rng, 5, 17)]
    events = [e for f in frames for e in frame_events(f)]
    case, result = _run(SMALL, events, idle=0.3, backpressure=0.3, seed=5)
    assert case.probes["status.frames"] == 4 and case.probes["status.errors"] == 0


def test_cycle_model(camera):
    frame = camera[:12, :20]
    _, result = _run(SMALL, frame_events(frame))
    assert result.input_cycles == list(range(frame.size))
    assert result.cycles == TakePatch.expected_cycles(SMALL, 20, 12)


@pytest.mark.parametrize("w", [2, 3, 5, 6])
def test_patch_sizes(w):
    p = CoreParams(patch_size=w, max_width=20, max_height=16)
    rng = np.random.default_rng(w)
    events = frame_events(_frame(rng, w + 3, w + 6)) + frame_events(_frame(rng, w, w))
    _run(p, events, idle=0.2, backpressure=0.2, seed=w)


@pytest.mark.parametrize("idle", [0.0, 0.3])
def test_frames_two_pixels_wide(idle):
    """W = 2, frames of width 2: a pixel's column is read in the cycle the
    column of the pixel two before (the one above it) is written back."""
    p = CoreParams(patch_size=2, max_width=20, max_height=16)
    rng = np.random.default_rng(7)
    events = [e for h in (6, 2, 5) for e in frame_events(_frame(rng, h, 2))]
    case, _ = _run(p, events, idle=idle, backpressure=idle, seed=3)
    assert case.probes["status.frames"] == 3


def _cut(events, at):
    return events[:at] + events[at + 1:]


def _malformed(rng):
    good = frame_events(_frame(rng, 6, 10))
    short = list(good)
    short[25] = (short[25][0], False, True, False)          # eol at column 5 of line 2
    long_ = [e if i != 19 else (e[0], False, False, False) for i, e in enumerate(good)]
    early = good[:33] + frame_events(_frame(rng, 5, 8))      # sof in mid-frame
    wide = frame_events(_frame(rng, 5, 41))                  # beyond max_width = 40
    tall = frame_events(_frame(rng, 25, 8))                  # beyond max_height = 24
    thin = frame_events(_frame(rng, 6, 3))                   # narrower than a 4x4 patch
    low = frame_events(_frame(rng, 3, 9))                    # lower than a patch
    stray = [(7, False, False, False)] * 5
    eof_early = good[:35] + [(1, False, False, True)]        # eof in mid-line
    return {"SHORT_LINE": short, "LONG_LINE": long_, "EARLY_SOF": early,
            "TOO_LARGE": wide, "TOO_LARGE_rows": tall, "TOO_SMALL": thin,
            "TOO_SMALL_rows": low, "NO_SOF": stray, "SHORT_LINE_eof": eof_early}


@pytest.mark.parametrize("kind", list(_malformed(np.random.default_rng(0))))
def test_malformed_frame_is_flagged_and_the_next_frame_is_clean(kind):
    rng = np.random.default_rng(0)
    bad = _malformed(rng)[kind]
    after = frame_events(_frame(np.random.default_rng(9), 7, 11))
    case, result = _run(SMALL, bad + after + after, idle=0.2, backpressure=0.3, seed=2)
    assert case.probes["status.errors"] == 1
    assert case.probes["status.last_error"] == VideoError[kind.split("_rows")[0]
                                                          .split("_eof")[0]]
    assert case.probes["status.frames"] == 2 + (kind == "EARLY_SOF")


def test_everything_malformed_at_once():
    rng = np.random.default_rng(4)
    events = []
    for stream in _malformed(rng).values():
        events += stream + frame_events(_frame(rng, 5, 6))
    case, _ = _run(SMALL, events, idle=0.1, backpressure=0.5, seed=8)
    assert case.probes["status.errors"] == 9


def test_malformed_frames_on_icarus():
    """The same counters through the emitted Verilog's status ports."""
    rng = np.random.default_rng(4)
    events = []
    for stream in list(_malformed(rng).values())[:4]:
        events += stream + frame_events(_frame(rng, 5, 6))
    case = take_patch_case(SMALL, events, idle=0.1, backpressure=0.3, seed=8)
    result = run_case(case, TakePatch(SMALL), "icarus")
    assert_matches(case, result)
    assert result.probes["status.errors"] == 4
