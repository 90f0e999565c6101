"""Arithmetic helpers shared by the blocks: balanced adder trees."""

from amaranth.hdl import Value

__all__ = ["tree_sum", "popcount", "first_code"]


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
