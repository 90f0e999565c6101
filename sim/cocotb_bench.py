"""The cocotb test module: runs a BenchConfig file on the design under test.

Loaded by the simulator (never by pytest); `sim.cocotb_run` writes the
config and reads the result, both JSON, through two environment variables.
"""

import json
import os

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import FallingEdge, First, ReadOnly, RisingEdge, Timer
from cocotb.utils import get_sim_time

from .engine import BenchConfig, SimulationTimeout, run_bench

CONFIG_ENV, RESULT_ENV = "BRFCORE_BENCH_CONFIG", "BRFCORE_BENCH_RESULT"


class _CocotbIO:
    def __init__(self, dut):
        self.dut = dut

    def set(self, port, member, value):
        getattr(self.dut, f"{port}__{member}").value = value

    def set_top(self, name, value):
        getattr(self.dut, name).value = value

    def _handle(self, port, member=None):
        return getattr(self.dut, port if member is None else f"{port}__{member}")

    def get(self, port, member=None):
        return int(self._handle(port, member).value)

    async def begin_cycle(self):
        await FallingEdge(self.dut.clk)

    async def settle(self):
        await ReadOnly()

    async def end_cycle(self):
        pass

    async def skip_until(self, outputs, inputs, max_cycles):
        """At a falling edge: run until an output's valid or an input's ready
        rises (or max_cycles pass), to the next falling edge; the cycles skipped."""
        start = get_sim_time("ns")
        edges = [RisingEdge(self._handle(port, "valid")) for port in outputs]
        edges += [RisingEdge(self._handle(port, "ready")) for port in inputs]
        await First(*edges, Timer(max_cycles * 10, "ns"))
        await FallingEdge(self.dut.clk)
        return int((get_sim_time("ns") - start) // 10)

    async def wait_until(self, port, member, max_cycles):
        # one trigger, not a Python step per cycle: the simulator runs natively
        start = get_sim_time("ns")
        signal = self._handle(port, member)
        if not int(signal.value):
            await First(RisingEdge(signal), Timer(max_cycles * 10, "ns"))
        await ReadOnly()
        if not int(signal.value):
            return None
        return int((get_sim_time("ns") - start) // 10)


@cocotb.test()
async def run_config(dut):
    with open(os.environ[CONFIG_ENV]) as f:
        config = BenchConfig.from_json(json.load(f))
    for port in {item[0] for item in config.inputs} | set(config.idle_ports):
        getattr(dut, f"{port}__valid").value = 0
        getattr(dut, f"{port}__payload").value = 0
    for port in config.outputs:
        getattr(dut, f"{port}__ready").value = 0
    dut.rst.value = 1
    cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
    for _ in range(2):
        await RisingEdge(dut.clk)
    await FallingEdge(dut.clk)
    dut.rst.value = 0
    try:
        doc = (await run_bench(_CocotbIO(dut), config)).to_json()
    except SimulationTimeout as e:
        doc = {"error": str(e)}
    with open(os.environ[RESULT_ENV], "w") as f:
        json.dump(doc, f)
