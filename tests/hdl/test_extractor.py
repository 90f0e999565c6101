"""The whole feature extraction pipeline against the golden model."""

import numpy as np
import pytest

from brfcore import CoreParams
from brfcore.hdl.extractor import FeatureExtractor
from brfcore.model.images import bundled_image
from brfcore.model.video import VideoError, frame_events
from brfcore.sim.cases import extractor_case, run_case

from helpers import assert_matches, learned_dictionary, random_dictionary

SMALL = CoreParams(max_width=64, max_height=32)


@pytest.fixture(scope="module")
def frames(camera):
    coins = bundled_image("coins")
    return [camera[200:212, 100:130], coins[100:104, 50:54], camera[300:310, 40:57]]


def test_real_frames_back_to_back(frames, dictionary):
    case = extractor_case(SMALL, dictionary, frames, idle=0.3, backpressure=0.3, seed=1)
    result = run_case(case, FeatureExtractor(SMALL, dictionary=dictionary), "amaranth")
    assert_matches(case, result)


def test_icarus(frames, dictionary):
    case = extractor_case(SMALL, dictionary, frames[:2], idle=0.2, backpressure=0.2, seed=2)
    result = run_case(case, FeatureExtractor(SMALL, dictionary=dictionary), "icarus")
    assert_matches(case, result)


@pytest.mark.parametrize("fold", [100, 20])
def test_cycle_model(fold, frames, dictionary):
    frame = frames[0]
    folded = SMALL.replace(fold=fold)
    case = extractor_case(folded, dictionary, [frame])
    dut = FeatureExtractor(folded, dictionary=dictionary)
    assert dut.cycles_per_pixel == -(-100 // fold)
    result = run_case(case, dut, "amaranth")
    assert_matches(case, result)
    assert result.cycles == dut.expected_cycles(frame.shape[1], frame.shape[0])


def test_dictionary_reload_between_frames(frames, dictionary, params):
    other = random_dictionary(SMALL, 5)
    case = extractor_case(SMALL, dictionary, frames, loads=[(1, other, None)],
                          idle=0.2, backpressure=0.2, seed=4)
    assert_matches(case, run_case(case, FeatureExtractor(SMALL, dictionary=dictionary),
                                  "amaranth"))


def test_commit_during_a_frame_waits_for_its_end(frames, dictionary):
    """Writes from cycle 100, committed inside frame 0 (360 pixels): frame 0
    keeps the old fields throughout, frames 1 and 2 see the new ones."""
    other = random_dictionary(SMALL, 6)
    case = extractor_case(SMALL, dictionary, frames, loads=[(0, other, 100)],
                          idle=0.2, backpressure=0.2, seed=5)
    result = run_case(case, FeatureExtractor(SMALL, dictionary=dictionary), "amaranth")
    assert_matches(case, result)
    ports = [item[0] for item in case.config.inputs]
    commit = result.input_cycles[len(ports) - 1 - ports[::-1].index("load")]
    last_pixel_of_frame0 = result.input_cycles[ports.index("i") + frames[0].size - 1]
    assert 100 < commit < last_pixel_of_frame0


def test_malformed_frames_are_flagged_and_recovered(frames, dictionary):
    good = frame_events(frames[2])
    short = list(good)
    short[20] = (short[20][0], False, True, False)
    early = good[:40] + good
    wide = frame_events(np.zeros((5, 65), int))
    streams = [short, good, early, wide, good]
    case = extractor_case(SMALL, dictionary, streams, idle=0.2, backpressure=0.3, seed=6)
    case.config.probes = ["status.frames", "status.errors", "status.last_error"]
    result = run_case(case, FeatureExtractor(SMALL, dictionary=dictionary), "amaranth")
    assert_matches(case, result)
    assert result.probes == {"status.frames": 3, "status.errors": 3,
                             "status.last_error": VideoError.TOO_LARGE}


@pytest.mark.parametrize("w, k, m, f, fold", [
    (2, 1, 0.0, 0, 1), (3, 7, -0.5, 2, 3), (5, 20, 1.0, 0, 20), (6, 9, 0.75, 4, 9),
    (4, 37, -1.25, 2, 10)])
def test_parameter_sweep(w, k, m, f, fold, camera):
    p = CoreParams(patch_size=w, num_fields=k, sparsity=m, sparsity_frac_bits=f,
                   max_width=32, max_height=16, fold=fold)
    d = learned_dictionary(p) if k >= 8 and w <= 5 else random_dictionary(p, k)
    frames = [camera[150:150 + w + 3, 60:60 + w + 5], camera[10:10 + w, 10:10 + w]]
    case = extractor_case(p, d, frames, idle=0.2, backpressure=0.2, seed=k)
    assert_matches(case, run_case(case, FeatureExtractor(p, dictionary=d), "amaranth"))


@pytest.mark.full
def test_full_frames_on_verilator(dictionary, params):
    """A real 640 x 512 frame at one pixel per clock, then a dictionary reload
    and a second frame of another size, all bit-exact."""
    from brfcore.model.images import benchmark_frame
    big, small = benchmark_frame(512, 640), benchmark_frame(120, 200)
    dut = FeatureExtractor(params, dictionary=dictionary)
    case = extractor_case(params, dictionary, [big])
    result = run_case(case, dut, "verilator")
    assert_matches(case, result)
    assert result.cycles == dut.expected_cycles(640, 512)
    assert result.cycles / big.size <= 1.01
    other = random_dictionary(params, 8)
    case = extractor_case(params, dictionary, [small, small], loads=[(1, other, None)],
                          idle=0.1, backpressure=0.1, seed=9)
    assert_matches(case, run_case(case, FeatureExtractor(params, dictionary=dictionary),
                                  "verilator"))
