"""Arithmetic helpers shared by the blocks: balanced adder trees, bit-plane counters."""

from amaranth.hdl import Cat, Signal, Value

__all__ = ["tree_sum", "popcount", "first_code", "column_counts", "times_constant"]


def tree_sum(values):
    """The sum of a list of values as a balanced tree of two-input adders."""
    values = [Value.cast(v) for v in values]
    if not values:
        raise ValueError("tree_sum needs at least one value")
    while len(values) > 1:
        paired = [a + b for a, b in zip(values[0::2], values[1::2])]
        values = paired + values[len(paired) * 2:]
    return values[0]


def first_code(m, target, cases):
    """Drive `target` with the code of the first true condition of
    [(condition, code)], 0 when none holds: a priority encoder of error codes."""
    for n, (condition, code) in enumerate(cases):
        with (m.If if n == 0 else m.Elif)(condition):
            m.d.comb += target.eq(code)


def popcount(value):
    """The number of 1 bits of a value, as a balanced adder tree."""
    value = Value.cast(value)
    return tree_sum([value[i] for i in range(len(value))])


def column_counts(m, vectors, name="count"):
    """[count_j]: the number of `vectors` whose bit j is set, for every bit j
    (each count bit_length(len(vectors)) bits). Computed on whole vectors: a
    carry-save tree of bitwise full and half adders over bit planes, each
    adder output a signal of its own, so the logic is as many wide
    XOR/AND/OR operations as there are adders, whatever the vectors' width."""
    vectors = [Value.cast(v) for v in vectors]
    width = max(len(v) for v in vectors)
    planes = [list(vectors)]                      # planes[w]: vectors of weight 2^w

    def wire(value, w):
        sig = Signal(width, name=f"{name}_w{w}_{len(planes[w])}")
        m.d.comb += sig.eq(value)
        return sig

    w = 0
    while w < len(planes):
        column = planes[w]
        while len(column) > 1:
            if len(planes) == w + 1:
                planes.append([])
            take = 3 if len(column) >= 3 else 2
            a, b, c = column.pop(), column.pop(), (column.pop() if take == 3 else 0)
            carry = (a & b) | (a & c) | (b & c) if take == 3 else a & b
            planes[w + 1].append(wire(carry, w + 1))
            column.insert(0, wire(a ^ b ^ c if take == 3 else a ^ b, w))
        w += 1
    bits = [column[0] for column in planes]
    return [Cat(*(plane[j] for plane in bits)) for j in range(width)]


def times_constant(value, k, plus=0):
    """value * k + plus for a constant k >= 0: shifted copies of value, added
    and subtracted by the canonical signed digits of k, in one sum (for k = 640
    and a plus: three operands, one carry-save level and one carry chain)."""
    terms, shift = [], 0
    while k:
        if k & 1:
            digit = 2 - (k & 3)                    # +1, or -1 when the next bit is set too
            terms.append((digit, value << shift))
            k -= digit
        k >>= 1
        shift += 1
    total = Value.cast(plus)
    for digit, term in terms:
        total = total + term if digit > 0 else total - term
    return total
