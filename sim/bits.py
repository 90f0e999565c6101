"""numpy arrays <-> packed bit vectors, the one conversion every harness uses.

Element 0 of a vector sits in the least significant bits: the order of an
Amaranth `ArrayLayout` and of a Verilog port made from it.
"""

import numpy as np

__all__ = ["pack", "unpack", "pack_rows", "unpack_rows"]


def _check(elem_bits):
    if not 1 <= elem_bits <= 64:
        raise ValueError(f"elem_bits = {elem_bits} is out of range: allowed 1..64")


def pack_rows(rows, elem_bits):
    """(N, count) non-negative integers -> N Python ints of count*elem_bits bits."""
    _check(elem_bits)
    rows = np.asarray(rows)
    if rows.ndim != 2:
        raise ValueError(f"rows must be 2-D (N, count), not of shape {rows.shape}")
    if rows.size and (rows.min() < 0 or (elem_bits < 64 and int(rows.max()) >> elem_bits)):
        raise ValueError(f"a value does not fit in {elem_bits} unsigned bits")
    n, count = rows.shape
    shifts = np.arange(elem_bits, dtype=np.uint64)
    bits = ((rows.astype(np.uint64)[..., None] >> shifts) & np.uint64(1)).astype(np.uint8)
    bits = bits.reshape(n, count * elem_bits)
    packed = np.packbits(bits, axis=1, bitorder="little")
    return [int.from_bytes(row.tobytes(), "little") for row in packed]


def unpack_rows(words, elem_bits, count):
    """N ints -> (N, count) uint64 array of elem_bits-bit elements."""
    _check(elem_bits)
    total = elem_bits * count
    nbytes = (total + 7) // 8
    words = list(words)
    if any(w < 0 or w >> total for w in words):
        raise ValueError(f"a word does not fit in {total} bits")
    raw = np.frombuffer(b"".join(int(w).to_bytes(nbytes, "little") for w in words),
                        np.uint8).reshape(len(words), nbytes)
    bits = np.unpackbits(raw, axis=1, count=total, bitorder="little")
    bits = bits.reshape(len(words), count, elem_bits).astype(np.uint64)
    return (bits << np.arange(elem_bits, dtype=np.uint64)).sum(axis=2, dtype=np.uint64)


def pack(values, elem_bits):
    """A 1-D array of elements -> one int."""
    return pack_rows(np.asarray(values).reshape(1, -1), elem_bits)[0]


def unpack(word, elem_bits, count):
    """One int -> a 1-D array of `count` elements."""
    return unpack_rows([word], elem_bits, count)[0]
