"""A CPU without DMA on SystemBench's register port, in Amaranth's simulator.

RegisterCpu is what a C program on the FPGA's processor does with
include/brfcore_regs.h, one Avalon-MM access at a time: it writes register
programs (brfcore.programs), pushes requests through REQUEST_START / _END /
_TAG / _PUSH, and polls STATUS for a held result, which it reads from
RESULT_META, the RESULT_FV window (only when WANT_FV) and the
RESULT_LIKELIHOOD window before RESULT_POP releases it. Random idle cycles
(`idle`) come before each access, as a busy CPU's would.
"""

import random
from dataclasses import dataclass

from amaranth.hdl import Value

from ..hdl.layouts import pack
from ..programs import request_program
from ..registers import RegisterMap
from .system import csr_layout

__all__ = ["RegisterCpu", "CpuResult"]


@dataclass(frozen=True)
class CpuResult:
    """A result as the CPU reads it (fv is () when its request did not want it)."""
    tag: int
    last: int
    want_fv: int
    error: int
    label: int
    likelihoods: tuple          # J entries, signed
    fv: tuple


class RegisterCpu:
    def __init__(self, ctx, bench, *, idle=0.0, seed=0):
        self.ctx, self.bench = ctx, bench
        self.params, self.map = bench.params, RegisterMap(bench.params)
        self._layout = csr_layout(bench.params)
        self._rng, self._idle = random.Random(seed), idle
        self.accesses = 0

    def _address(self, where):
        return self.map.offset(where) if isinstance(where, str) else where

    async def _access(self, where, data, write):
        ctx, port = self.ctx, self.bench.csr
        while self._rng.random() < self._idle:
            await ctx.tick()
        ctx.set(Value.cast(port.payload), pack(self._layout, 
            {"address": self._address(where) // 4, "data": data, "write": write}))
        ctx.set(port.valid, 1)
        await ctx.tick().until(port.ready)
        ctx.set(port.valid, 0)
        self.accesses += 1

    async def write(self, where, word):
        await self._access(where, word, 1)

    async def read(self, where):
        await self._access(where, 0, 0)
        answer = self.bench.csr_data
        self.ctx.set(answer.ready, 1)
        while True:
            _, _, valid, word = await self.ctx.tick().sample(answer.valid, answer.payload)
            if valid:
                break
        self.ctx.set(answer.ready, 0)
        return word

    async def read_fields(self, register):
        return self.map.decode(register, await self.read(register))

    async def run(self, program):
        """Write a register program: [(byte address, word)]."""
        for address, word in program:
            await self.write(address, word)

    async def push(self, rect, *, tag, want_fv=False, last=False):
        """One request; the PUSH write waits while the previous one is not taken."""
        await self.run(request_program(self.params, rect, tag=tag, want_fv=want_fv, last=last))

    async def take_result(self):
        """The held result, read and released; None if none is held."""
        meta = await self.read_fields("RESULT_META")
        if not meta["VALID"]:
            return None
        p = self.params
        fv_window, lk_window = self.map.window("RESULT_FV"), self.map.window("RESULT_LIKELIHOOD")
        fv = tuple([await self.read(fv_window.address(g)) for g in range(p.feature_len)]
                   if meta["WANT_FV"] else ())
        likelihoods = []
        for j in range(p.num_classes):
            words = [await self.read(lk_window.address(j, word=n))
                     for n in range(lk_window.words)]
            value = sum(w << (32 * n) for n, w in enumerate(words))
            bits = 32 * lk_window.words
            likelihoods.append(value - (1 << bits) if value >> (bits - 1) else value)
        await self.write("RESULT_POP", self.map.encode("RESULT_POP", POP=1))
        return CpuResult(meta["TAG"], meta["LAST"], meta["WANT_FV"], meta["ERROR"],
                         meta["LABEL"], tuple(likelihoods), fv)
