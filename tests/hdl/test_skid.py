"""The skid buffer: every item once, in order, through idle and backpressure;
a cycle of latency."""

import numpy as np
import pytest
from amaranth.hdl import unsigned

from brfcore.hdl.skid import SkidBuffer
from brfcore.sim.cases import Case, run_case
from brfcore.sim.engine import BenchConfig

from helpers import assert_matches


def _case(n, **kw):
    words = np.random.default_rng(n).integers(0, 1 << 16, n).tolist()
    config = BenchConfig(inputs=[("i", w) for w in words], outputs={"o": n},
                         max_cycles=20 * n + 100, **kw)
    return Case(config, {"o": words})


@pytest.mark.parametrize("idle, backpressure, seed", [
    (0.0, 0.5, 1), (0.4, 0.4, 2), (0.0, 0.9, 3), (0.7, 0.1, 4)])
def test_items_pass_once_in_order(idle, backpressure, seed):
    case = _case(200, idle=idle, backpressure=backpressure, seed=seed)
    assert_matches(case, run_case(case, SkidBuffer(unsigned(16)), "amaranth"))


def test_cycle_model():
    case = _case(50)
    result = run_case(case, SkidBuffer(unsigned(16)), "amaranth")
    assert_matches(case, result)
    assert result.input_cycles == list(range(50))
    assert result.output_cycles["o"] == [c + SkidBuffer.latency for c in range(50)]
