"""Requests over a stored frame, pooled and classified, against the model."""

import numpy as np
import pytest
from amaranth.hdl import unsigned

from brfcore import CoreParams
from brfcore.hdl.region_classifier import RegionClassifier
from brfcore.model import extract_pfv, train_classifier
from brfcore.model.pool import pool_features
from brfcore.sim.cases import region_case, run_case

from helpers import assert_matches, learned_dictionary


def _rects(rng, n, shape, side):
    r0, c0 = rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)
    r1 = np.minimum(shape[0] + 1, r0 + rng.integers(-1, side, n))
    c1 = np.minimum(shape[1] + 1, c0 + rng.integers(-1, side, n))
    return np.stack([r0, c0, r1, c1], 1)


def _setup(camera, params, dictionary, shape):
    frame = camera[150:150 + shape[0], 200:200 + shape[1]]
    volume = extract_pfv(frame, dictionary, params)
    rng = np.random.default_rng(params.num_fields)
    rects = np.concatenate([_rects(rng, 14, shape, 20), [[0, 0, shape[0] - 1, shape[1] - 1]]])
    # a classifier trained on real FVs: does the window's left half hold more edges?
    train = _rects(np.random.default_rng(1), 300, shape, 16).clip(0, [shape[0] - 1,
                                                                     shape[1] - 1] * 2)
    train = train[(train[:, 2] >= train[:, 0]) & (train[:, 3] >= train[:, 1])]
    fvs = pool_features(volume, train, params)
    k = params.num_fields
    labels = (fvs[:, :k].sum(1) + fvs[:, 2 * k:3 * k].sum(1) >
              fvs[:, k:2 * k].sum(1) + fvs[:, 3 * k:].sum(1)).astype(int)
    model = train_classifier(fvs, labels, params, max_iter=20000).quantized
    return volume, rects, model


def test_amaranth_small(camera):
    p = CoreParams(max_width=32, max_height=24, num_fields=8, num_classes=3, max_quadrant=12,
                   macs=5)
    volume, rects, model = _setup(camera, p, learned_dictionary(p), (24, 32))
    want = np.arange(len(rects)) % 2
    case = region_case(p, volume, rects, model, want_fv=want, idle=0.2, backpressure=0.3,
                       seed=1)
    dut = RegionClassifier(p, tag=unsigned(8), model=model, init=case.memory,
                           size=case.frame_size)
    assert_matches(case, run_case(case, dut, "amaranth"))


@pytest.mark.parametrize("simulator", ["icarus", "verilator"])
def test_verilog_at_k_100(simulator, camera, dictionary):
    p = CoreParams(max_width=40, max_height=24)
    volume, rects, model = _setup(camera, p, dictionary, (24, 40))
    case = region_case(p, volume, rects[:8], model, idle=0.1, backpressure=0.2, seed=2)
    dut = RegionClassifier(p, tag=unsigned(8), model=model, init=case.memory,
                           size=case.frame_size)
    assert_matches(case, run_case(case, dut, simulator))


def _band_groups(shape, seed):
    rng = np.random.default_rng(seed)
    rects = _rects(rng, 10, shape, 16)
    windows = [[r, c, r + 11, c + 11] for r in range(0, shape[0] - 11, 6)
               for c in range(0, shape[1] - 11, 10)]
    return [rects, windows]


def test_band_store_amaranth_small(camera):
    """The paper's path: external memory, band, summer, classifier; two frames,
    a group each, random memory timing."""
    from brfcore.sim.cases import region_band_case
    from brfcore.sim.memory_model import MemoryBench, MemoryTiming
    p = CoreParams(max_width=32, max_height=24, num_fields=8, num_classes=3, max_quadrant=8,
                   band_lines=18, mem_burst=4, mem_pending=2, request_depth=16, macs=5)
    volume, _, model = _setup(camera, p, learned_dictionary(p), (24, 32))
    groups = _band_groups((24, 32), 3)
    case = region_band_case(p, [volume, volume[::-1].copy()], groups, model, idle=0.2,
                            backpressure=0.3, seed=4)
    dut = MemoryBench(RegionClassifier(p, tag=unsigned(8), model=model, store="band"), p,
                      timing=MemoryTiming(wait=50, latency=5, spread=3, gap=30))
    assert_matches(case, run_case(case, dut, "amaranth"))


@pytest.mark.parametrize("simulator", ["icarus", "verilator"])
def test_band_store_verilog_at_k_100(simulator, camera, dictionary):
    from brfcore.sim.cases import region_band_case
    from brfcore.sim.memory_model import MemoryBench, MemoryTiming
    p = CoreParams(max_width=40, max_height=24, max_quadrant=8, band_lines=16, mem_burst=8,
                   mem_pending=4, request_depth=16)
    volume, _, model = _setup(camera, p, dictionary, (24, 40))
    groups = [g[:5] for g in _band_groups((24, 40), 5)]
    case = region_band_case(p, [volume, volume[:, ::-1].copy()], groups, model, idle=0.1,
                            backpressure=0.2, seed=2)
    dut = MemoryBench(RegionClassifier(p, tag=unsigned(8), model=model, store="band"), p,
                      timing=MemoryTiming(wait=40, latency=8, spread=7))
    assert_matches(case, run_case(case, dut, simulator))
