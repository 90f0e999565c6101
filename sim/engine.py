"""The cycle engine shared by every simulator: streams in, streams out.

The same code drives Amaranth's simulator and cocotb (Icarus, Verilator)
through a small adapter, so that with one seed every simulator sees the same
stimulus on the same cycles and the cycle counts can be compared exactly.

Inputs are one serial program of (port, payload) transfers, offered in order
(an optional random idle gap before each; `valid` is held until the transfer).
Each output port takes an expected number of transfers under random
backpressure; after the last one the engine keeps `ready` high for
`drain_cycles` and records any further transfer as extra.
"""

import random
from dataclasses import dataclass, field

__all__ = ["BenchConfig", "BenchResult", "SimulationTimeout", "run_bench", "complete_config"]


class SimulationTimeout(RuntimeError):
    """The design did not produce the expected transfers within max_cycles."""


@dataclass
class BenchConfig:
    inputs: list                 # [(port, payload int)], in order
    outputs: dict                # {port: expected transfer count}
    idle: float = 0.0            # chance of an idle cycle before each input
    backpressure: float = 0.0    # chance that an output is not ready on a cycle
    seed: int = 0
    max_cycles: int = 1_000_000
    drain_cycles: int = 16
    idle_ports: list = field(default_factory=list)   # input streams held idle throughout
    probes: list = field(default_factory=list)       # "port.member" read after the run
    until: str = ""             # "port.member": no streams, run until this flag is 1
    constants: dict = field(default_factory=dict)    # {top-level input: value} held throughout

    def to_json(self):
        return {"inputs": [[p, int(v)] for p, v in self.inputs], "outputs": self.outputs,
                "idle": self.idle, "backpressure": self.backpressure, "seed": self.seed,
                "max_cycles": self.max_cycles, "drain_cycles": self.drain_cycles,
                "idle_ports": self.idle_ports, "probes": self.probes, "until": self.until,
                "constants": self.constants}

    @classmethod
    def from_json(cls, doc):
        doc = dict(doc)
        doc["inputs"] = [(p, int(v)) for p, v in doc["inputs"]]
        return cls(**doc)


@dataclass
class BenchResult:
    input_cycles: list = field(default_factory=list)       # cycle of each input transfer
    outputs: dict = field(default_factory=dict)            # {port: [payload int]}
    output_cycles: dict = field(default_factory=dict)      # {port: [cycle]}
    extra: dict = field(default_factory=dict)              # {port: count past expected}
    violations: list = field(default_factory=list)         # stream rule breaches seen
    cycles: int = 0                                        # cycles until the last output
    probes: dict = field(default_factory=dict)             # {"port.member": int}

    def to_json(self):
        return self.__dict__

    @classmethod
    def from_json(cls, doc):
        return cls(**doc)


def _probe(io, name):
    port, _, member = name.partition(".")
    return io.get(port, member or None)


def stream_ports(component):
    """(input stream names, output stream names) of a component's signature."""
    from amaranth.lib import stream
    from amaranth.lib.wiring import In
    ins, outs = [], []
    for name, member in component.signature.members.items():
        if member.is_signature and isinstance(member.signature, stream.Signature):
            (ins if member.flow == In else outs).append(name)
    return ins, outs


def complete_config(component, config):
    """The config with every stream of the component named: unused inputs held
    idle, unlisted outputs expected to stay silent (their transfers are extra)."""
    from dataclasses import replace
    ins, outs = stream_ports(component)
    unknown = ({p for p, _ in config.inputs} - set(ins)) | (set(config.outputs) - set(outs))
    if unknown:
        raise ValueError(f"no such stream port(s): {sorted(unknown)}: inputs {ins}, "
                         f"outputs {outs}")
    used = {p for p, _ in config.inputs}
    return replace(config, idle_ports=[p for p in ins if p not in used],
                   outputs={**{p: 0 for p in outs}, **config.outputs})


async def run_bench(io, config):
    """Run `config` through `io`, an adapter with:

    set(port, member, value), get(port, member) -> int,
    async begin_cycle(), async settle(), async end_cycle(),
    async wait_until(port, member, max_cycles) -> cycles or None,
    set_top(name, value).
    """
    for name, value in config.constants.items():
        io.set_top(name, value)
    if config.until:
        port, _, member = config.until.partition(".")
        cycles = await io.wait_until(port, member or None, config.max_cycles)
        if cycles is None:
            raise SimulationTimeout(f"{config.until} not set in {config.max_cycles} cycles")
        result = BenchResult(cycles=cycles)
        for name in config.probes:
            result.probes[name] = _probe(io, name)
        return result
    rng_in = random.Random(config.seed)
    rng_out = {p: random.Random(f"{config.seed}/{p}") for p in config.outputs}
    result = BenchResult(outputs={p: [] for p in config.outputs},
                         output_cycles={p: [] for p in config.outputs},
                         extra={p: 0 for p in config.outputs})
    inputs, next_input, offered = config.inputs, 0, None
    ports_in = sorted({p for p, _ in inputs} | set(config.idle_ports))
    done_at = None
    waiting = {}                          # output port -> payload offered, not taken
    for cycle in range(config.max_cycles):
        await io.begin_cycle()
        if offered is None and next_input < len(inputs):
            if not (config.idle and rng_in.random() < config.idle):
                offered = next_input
                next_input += 1
        for port in ports_in:
            active = offered is not None and inputs[offered][0] == port
            io.set(port, "valid", int(active))
            if active:
                io.set(port, "payload", inputs[offered][1])
        draining = done_at is not None
        ready = {p: int(draining or not (config.backpressure and
                                          rng_out[p].random() < config.backpressure))
                 for p in config.outputs}
        for port, value in ready.items():
            io.set(port, "ready", value)
        await io.settle()
        if offered is not None and io.get(inputs[offered][0], "ready"):
            result.input_cycles.append(cycle)
            offered = None
        for port, expected in config.outputs.items():
            valid = io.get(port, "valid")
            payload = io.get(port, "payload") if valid else None
            if port in waiting and (not valid or payload != waiting[port]):
                if len(result.violations) < 10:
                    result.violations.append(
                        f"cycle {cycle}: {port} " + ("dropped valid before the transfer"
                                                     if not valid else "changed its payload "
                                                     "while waiting for ready"))
            waiting.pop(port, None)
            if valid and not ready[port]:
                waiting[port] = payload
            if ready[port] and valid:
                if len(result.outputs[port]) < expected:
                    result.outputs[port].append(payload)
                    result.output_cycles[port].append(cycle)
                else:
                    result.extra[port] += 1
        if done_at is None and next_input == len(inputs) and offered is None and all(
                len(result.outputs[p]) == n for p, n in config.outputs.items()):
            done_at = cycle
            result.cycles = cycle + 1
        if done_at is not None and cycle - done_at >= config.drain_cycles:
            break
        await io.end_cycle()
    if done_at is not None:
        for name in config.probes:
            result.probes[name] = _probe(io, name)
        return result
    got = {p: len(v) for p, v in result.outputs.items()}
    raise SimulationTimeout(
        f"no completion in {config.max_cycles} cycles: {len(result.input_cycles)} of "
        f"{len(inputs)} inputs accepted, outputs {got} of {config.outputs}")
