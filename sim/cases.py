"""Test cases: stimulus for a block, the golden model's expected outputs, and
the comparison that reports mismatches with their frame coordinates."""

from dataclasses import dataclass, field

import numpy as np

from ..hdl.distance import field_load_layout
from ..model.binarize import binarize_patches, frame_patches
from ..model.dictionary import Dictionary
from ..model.extract import distances
from .bits import pack_rows, unpack_rows
from .engine import BenchConfig

__all__ = ["Case", "Mismatch", "distance_case", "reload_writes", "run_case", "compare"]


@dataclass
class Mismatch:
    port: str
    index: int
    coord: tuple
    expected: list
    got: list


@dataclass
class Case:
    """A BenchConfig with what every output must carry."""
    config: BenchConfig
    expected: dict                               # {port: (N, count) array}
    elem_bits: dict                              # {port: bits of one element}
    coords: dict = field(default_factory=dict)   # {port: [(row, col)] per output}


def compare(case, result, *, limit=10):
    """(number of mismatching outputs, the first `limit` as Mismatch)."""
    count, shown = 0, []
    for port, expected in case.expected.items():
        got_words = result.outputs[port]
        got = unpack_rows(got_words, case.elem_bits[port], expected.shape[1]) \
            if got_words else np.zeros((0, expected.shape[1]), np.uint64)
        n = min(len(got), len(expected))
        bad = np.flatnonzero((got[:n] != expected[:n]).any(axis=1)).tolist()
        bad += list(range(n, max(len(got), len(expected))))        # missing or extra
        bad += [len(expected)] * result.extra.get(port, 0)
        count += len(bad)
        coords = case.coords.get(port, [])
        for i in bad[:max(0, limit - len(shown))]:
            shown.append(Mismatch(port, i, coords[i] if i < len(coords) else None,
                                  expected[i].tolist() if i < len(expected) else None,
                                  got[i].tolist() if i < len(got) else None))
    return count, shown


def run_case(case, component, simulator, **kwargs):
    """Run a case on 'amaranth', 'icarus' or 'verilator'; returns the BenchResult."""
    if simulator == "amaranth":
        from .pysim import simulate_amaranth
        return simulate_amaranth(component, case.config, **kwargs)
    from .cocotb_run import simulate_verilog
    return simulate_verilog(component, case.config, simulator, **kwargs)


def distance_case(params, dictionary, frame, *, writes=(), idle=0.0, backpressure=0.0,
                  seed=0):
    """Every patch of `frame` through the binarize + distance stage.

    `writes` = [(n, index, field)]: dictionary writes offered just before the
    n-th patch (n = number of patches: after the last); the patches from n on
    must see them. An index >= K must be ignored.
    """
    patches = frame_patches(frame, params)
    codes = binarize_patches(patches, params)
    words = pack_rows(patches, params.pixel_bits)
    layout = field_load_layout(params)
    fields = dictionary.check(params).fields.copy()
    expected = np.empty((len(patches), params.num_fields), np.uint64)
    inputs, done = [], 0
    for n, index, value in sorted(writes, key=lambda w: w[0]) + [(len(patches), None, None)]:
        expected[done:n] = distances(codes[done:n], Dictionary(params.patch_size, fields))
        inputs += [("i", w) for w in words[done:n]]
        done = n
        if index is not None:
            inputs.append(("load", layout.const({"index": index, "field": value}).as_value().value))
            if index < params.num_fields:
                fields[index] = value
    w_out = frame.shape[1] - params.patch_size + 1
    a = params.patch_anchor
    coords = [(n // w_out + a, n % w_out + a) for n in range(len(patches))]
    config = BenchConfig(inputs=inputs, outputs={"o": len(patches)}, idle=idle,
                         backpressure=backpressure, seed=seed,
                         max_cycles=20 * (len(inputs) + 100))
    return Case(config, {"o": expected}, {"o": params.dist_bits}, {"o": coords})


def reload_writes(n, dictionary):
    """Writes that load a whole dictionary before the n-th patch."""
    return [(n, k, int(f)) for k, f in enumerate(dictionary.fields)]
