"""The whole core: loads through the registers, video in, requests, results, status."""

import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.model import QuantizedClassifier
from brfcore.model.detect import sliding_windows
from brfcore.sim.cases import run_case
from brfcore.sim.memory_model import MemoryTiming
from brfcore.sim.system import SystemBench, system_case

from conftest import assert_matches, learned_dictionary

SMALL = CoreParams(max_width=32, max_height=24, num_fields=8, num_classes=3, max_quadrant=8,
                   band_lines=18, mem_burst=4, mem_pending=2, request_depth=16)


def _model(params, seed):
    rng = np.random.default_rng(seed)
    coefs = rng.integers(*params.coef_range, (params.num_classes, params.feature_len),
                         endpoint=True)
    bias = rng.integers(*params.bias_range, params.num_classes, endpoint=True)
    return QuantizedClassifier(coefs, bias, np.arange(params.num_classes))


def _windows(shape, side, step):
    return sliding_windows(shape, side, step).tolist()


def test_frames_through_the_core(camera):
    """Two good frames of different sizes and a malformed one between them;
    the detection pattern and bad requests; random idle, backpressure and
    memory timing."""
    p = SMALL
    frames = [camera[100:124, 200:232], (camera[:20, :28], 10), camera[300:320, 50:78]]
    groups = [_windows((24, 32), 12, 6) + [[0, 0, 24, 3], [5, 5, 3, 9]] + [[8, 0, 23, 15]],
              [[0, 0, 3, 3], [2, 2, 9, 9]],            # the malformed frame: out of frame
              _windows((20, 28), 8, 6) + [[0, 0, 19, 27], [4, 4, 19, 11]]]
    case = system_case(p, learned_dictionary(p), _model(p, 1), frames, groups, idle=0.1,
                       backpressure=0.2, seed=3)
    dut = SystemBench(p, timing=MemoryTiming(wait=40, latency=6, spread=7, gap=20))
    assert_matches(case, run_case(case, dut, "amaranth"))


def test_soft_reset_in_mid_frame(camera):
    """A soft reset while a frame streams in and its PFVs are being written:
    the next frame and its requests are served exactly, nothing hangs, the
    leftover pixels count once as a video error."""
    p = SMALL
    frames = [camera[200:224, 100:132], camera[100:124, 200:232]]
    groups = [_windows((24, 32), 12, 4) + [[0, 0, 23, 15], [3, 3, 2, 2]]]
    dictionary, model = learned_dictionary(p), _model(p, 2)
    probe = system_case(p, dictionary, model, frames[1:], groups)
    video_start = next(item[2] for item in probe.config.inputs if item[0] == "video")
    case = system_case(p, dictionary, model, frames, groups, reset_at=video_start + 500,
                       backpressure=0.1, seed=5)
    dut = SystemBench(p, timing=MemoryTiming(wait=30, latency=5, spread=3))
    assert_matches(case, run_case(case, dut, "amaranth"))


@pytest.mark.parametrize("simulator", ["icarus",
                                       pytest.param("verilator", marks=pytest.mark.full)])
def test_core_in_verilog(camera, simulator):
    """The emitted core at K = 100: loads through the registers, two frames,
    detection windows and bad requests, random memory timing."""
    from brfcore.model import default_dictionary
    p = CoreParams(max_width=40, max_height=32, max_quadrant=8, band_lines=20, mem_burst=8,
                   mem_pending=4, request_depth=32, num_classes=4)
    frames = [camera[300:332, 100:140], camera[50:74, 60:100]]
    groups = [_windows((32, 40), 16, 8) + [[0, 0, 31, 9], [9, 9, 8, 8]],
              _windows((24, 40), 12, 6)[:6] + [[12, 0, 23, 39]]]
    case = system_case(p, default_dictionary(), _model(p, 3), frames, groups, idle=0.1,
                       backpressure=0.2, seed=6)
    # Icarus runs a comb process only once an input changes; the async FIFO's
    # Gray counters then start X: on Icarus the video comes on the core clock
    video_clock = "sync" if simulator == "icarus" else "pixel"
    dut = SystemBench(p, timing=MemoryTiming(wait=40, latency=9, spread=7, gap=20),
                      video_clock=video_clock)
    assert_matches(case, run_case(case, dut, simulator))


@pytest.mark.full
def test_full_frames_on_verilator(camera):
    """The paper's configuration (640 x 512, K = 100, J = 10, R = 64): two real
    frames back to back, each with the detection pattern (64 x 64 windows,
    step 32) and random rectangles of all sizes (three of them bad), idle video
    and result backpressure; every FV, likelihood, label and status counter
    against the model. The memory answers after 20 cycles, as in `brfcore bench
    core` (the same Verilog: one Verilator build); random memory timing is
    test_core_in_verilog's."""
    from brfcore.model import default_dictionary
    from brfcore.model.images import benchmark_frame
    from conftest import random_rects
    p = CoreParams()
    frames = [benchmark_frame(), np.pad(camera, ((0, 0), (64, 64)), mode="reflect")]
    rng = np.random.default_rng(11)
    groups = []
    for frame in frames:
        rects = np.concatenate([sliding_windows(frame.shape, 64, 32),
                                random_rects(rng, 60, frame.shape, 64),
                                [[0, 0, 511, 70], [5, 5, 3, 9], [480, 620, 500, 650]]])
        groups.append(rects[np.argsort(rects[:, 0], kind="stable")].tolist())
    case = system_case(p, default_dictionary(), _model(p, 4), frames, groups, idle=0.05,
                       backpressure=0.2, seed=12)
    dut = SystemBench(p, timing=MemoryTiming(latency=20))
    assert_matches(case, run_case(case, dut, "verilator"))
