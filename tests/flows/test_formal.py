"""The formal flow (brfcore.flows.formal): a real check proves, and the same
harness finds the break in a block that breaks the stream rule."""

import pytest
from amaranth.hdl import Module, unsigned
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from brfcore.flows.formal import CHECKS, run_check, stream_rules


class _Register(wiring.Component):
    """A stream register; `broken`: it lets its output go when it takes a new
    input, ready or not (valid not held until ready)."""

    i: In(stream.Signature(unsigned(4)))
    o: Out(stream.Signature(unsigned(4)))

    def __init__(self, broken):
        self.broken = broken
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        free = ~self.o.valid | self.o.ready
        m.d.comb += self.i.ready.eq(1 if self.broken else free)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(self.i.payload)]
        with m.Elif(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        return m


@pytest.mark.parametrize("broken, status", [(False, "PASS"), (True, "FAIL")])
def test_the_stream_rule_holds_or_is_broken(tmp_path, broken, status):
    result = run_check("register", dut=_Register(broken), rules=stream_rules(["i"], ["o"]),
                       depth=6, workdir=tmp_path)
    assert result["status"] == status
    assert bool(result["failed"]) == broken
    if broken:                                   # the assertion on the output's payload or valid
        assert "formal.py" in result["failed"][0]


def test_a_block_check_proves(tmp_path):
    assert "request_checker_streams" in CHECKS and len(CHECKS) >= 7
    result = run_check("request_checker_streams", workdir=tmp_path)
    assert (result["status"], result["failed"], result["depth"]) == ("PASS", [], 12)
