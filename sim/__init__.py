"""Simulation benches: one cycle engine for Amaranth's simulator and, through
cocotb, Icarus Verilog and Verilator."""

SIMULATORS = ("amaranth", "icarus", "verilator")
