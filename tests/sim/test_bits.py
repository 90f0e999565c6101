import numpy as np
import pytest

from brfcore.sim.bits import pack, pack_rows, unpack, unpack_rows


@pytest.mark.parametrize("elem_bits, count", [(1, 1), (5, 100), (8, 16), (11, 400), (64, 3)])
def test_round_trip(elem_bits, count):
    rng = np.random.default_rng(elem_bits)
    rows = rng.integers(0, 1 << min(elem_bits, 63), (7, count), dtype=np.uint64)
    if elem_bits == 64:
        rows[0, 0] = np.uint64(1 << 63)
    words = pack_rows(rows, elem_bits)
    assert np.array_equal(unpack_rows(words, elem_bits, count), rows)


def test_element_zero_is_least_significant():
    assert pack([1, 2, 3], 4) == 0x321
    assert unpack(0x321, 4, 3).tolist() == [1, 2, 3]


def test_out_of_range():
    with pytest.raises(ValueError, match="does not fit in 4 unsigned bits"):
        pack([16], 4)
    with pytest.raises(ValueError, match="does not fit in 8 bits"):
        unpack(256, 4, 2)
    with pytest.raises(ValueError, match="elem_bits = 0 is out of range"):
        pack([0], 0)
