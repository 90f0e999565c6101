"""The core's Verilog: Verilator's lint passes with the documented waivers, Icarus compiles it."""

import subprocess

from brfcore import CoreParams
from brfcore.hdl.core import Core
from brfcore.sim.cocotb_run import emit_verilog, verilator

# Amaranth's output: widths of constants and intermediate sums (WIDTH), unused
# bits of wide intermediate values (UNUSEDSIGNAL), case statements with a
# default assignment before them (CASEINCOMPLETE), one file of many modules
# (DECLFILENAME), registers with an initial value (PROCASSINIT: Amaranth's
# init, the FPGA's power-up value).
WAIVERS = ["-Wno-WIDTH", "-Wno-UNUSEDSIGNAL", "-Wno-CASEINCOMPLETE", "-Wno-DECLFILENAME",
           "-Wno-PROCASSINIT"]
PARAMS = CoreParams(max_width=64, max_height=48, num_fields=16, num_classes=4, max_quadrant=8,
                    request_depth=32)


def test_lint_and_compile(tmp_path):
    source = tmp_path / "brfcore_core.v"
    source.write_text(emit_verilog(Core(PARAMS), "brfcore_core"))
    lint = subprocess.run([verilator(), "--lint-only", "-Wall", *WAIVERS,
                           "--top-module", "brfcore_core", str(source)],
                          capture_output=True, text=True)
    assert lint.returncode == 0 and "%Warning" not in lint.stderr, lint.stderr[-3000:]
    icarus = subprocess.run(["iverilog", "-g2012", "-s", "brfcore_core", "-o",
                             str(tmp_path / "core.vvp"), str(source)],
                            capture_output=True, text=True)
    assert icarus.returncode == 0, icarus.stderr[-3000:]
