"""Run a stream component in Amaranth's simulator under the shared cycle engine."""

from pathlib import Path

from amaranth.hdl import Value
from amaranth.sim import Simulator

from .engine import complete_config, run_bench

__all__ = ["simulate_amaranth"]


class _AmaranthIO:
    def __init__(self, ctx, component):
        self.ctx, self.component = ctx, component

    def _signal(self, port, member=None):
        owner = getattr(self.component, port)
        return Value.cast(owner if member is None else getattr(owner, member))

    def set(self, port, member, value):
        self.ctx.set(self._signal(port, member), value)

    def set_top(self, name, value):
        self.ctx.set(getattr(self.component, name), value)

    def get(self, port, member=None):
        return self.ctx.get(self._signal(port, member))

    async def begin_cycle(self):
        pass

    async def settle(self):
        pass

    async def end_cycle(self):
        await self.ctx.tick()

    async def wait_until(self, port, member, max_cycles):  # member None: a top-level signal
        for cycle in range(max_cycles):
            if self.get(port, member):
                return cycle
            await self.ctx.tick()
        return None


def simulate_amaranth(component, config, *, waves=None):
    """Simulate `component` on `config` (a BenchConfig); returns a BenchResult.

    `waves`: a path for a VCD file of the run, or None.
    """
    if not config.until:
        config = complete_config(component, config)
    sim = Simulator(component)
    sim.add_clock(10e-9)
    box = {}

    async def bench(ctx):
        box["result"] = await run_bench(_AmaranthIO(ctx, component), config)

    sim.add_testbench(bench)
    if waves:
        Path(waves).parent.mkdir(parents=True, exist_ok=True)
        with sim.write_vcd(str(waves)):
            sim.run()
    else:
        sim.run()
    return box["result"]
