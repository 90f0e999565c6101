"""FPGA flow outputs: constraints, Quartus tree, _hw.tcl, memory images."""

import re
import subprocess

import numpy as np
import pytest
from amaranth.back import verilog
from amaranth.hdl import Module
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from brfcore import CoreParams
from brfcore.flows.quartus import (CONSTRAINTS, classifier_images, hw_tcl_text, qsf_text,
                                   read_hex, read_mif, sdc_text, write_core_project, write_hex,
                                   write_memory_images, write_mif, write_quartus_tree)
from brfcore.hdl.extractor import FeatureExtractor
from brfcore.model import default_dictionary
from brfcore.registers import READ_LATENCY
from brfcore.model.classify import QuantizedClassifier

from helpers import CORE_SMALL, random_classifier, random_dictionary

SMALL = CoreParams(max_width=16, max_height=8, num_fields=8)


def test_checked_in_constraints_are_the_generators_defaults():
    assert (CONSTRAINTS / "brfcore_core.sdc").read_text() == sdc_text()
    assert (CONSTRAINTS / "brfcore_core.qsf").read_text() == qsf_text()
    assert "set_global_assignment -name DEVICE 5SGXEA7N2F45C2" in qsf_text()
    assert 'set_global_assignment -name FAMILY "Stratix V"' in qsf_text()


_SDC_STUBS = """
proc get_ports {p} { return "port:$p" }
proc get_clocks {c} { return "clock:$c" }
proc derive_clock_uncertainty {} { puts "uncertainty" }
proc create_clock {-name name -period period target} { puts "clock $name $period $target" }
proc set_clock_groups {args} { puts "groups $args" }
"""


@pytest.mark.parametrize("kw, preset, periods", [
    ({}, "", {"pixel_clk": 50.0, "clk": 1000 / 300}),
    ({"pixel_mhz": 25, "core_mhz": 200}, "", {"pixel_clk": 40.0, "clk": 5.0}),
    ({}, "set CORE_CLOCK_MHZ 125\n", {"pixel_clk": 50.0, "clk": 8.0}),
])
def test_sdc_clocks_evaluated_by_tcl(kw, preset, periods):
    run = subprocess.run(["tclsh"], input=_SDC_STUBS + preset + sdc_text(**kw),
                         capture_output=True, text=True, check=True)
    lines = run.stdout.splitlines()
    clocks = {f[1]: (float(f[2]), f[3]) for f in map(str.split, lines) if f[0] == "clock"}
    assert {n: p for n, (p, _) in clocks.items()} == pytest.approx(periods)
    assert clocks["pixel_clk"][1] == "port:pixel_clk" and clocks["clk"][1] == "port:clk"
    assert "uncertainty" in lines
    assert "groups -asynchronous -group clock:pixel_clk -group clock:clk" in lines


def test_sdc_rejects_a_bad_clock():
    with pytest.raises(ValueError, match="core_mhz = 0 is out of range"):
        sdc_text(core_mhz=0)


def test_quartus_tree_of_the_feature_extractor(tmp_path):
    top = FeatureExtractor(SMALL)
    out = write_quartus_tree(top, tmp_path / "quartus")
    for f in ("brfcore_core.qsf", "brfcore_core.sdc", "brfcore_core.v", "build_brfcore_core.sh",
              "brfcore_core_hw.tcl"):
        assert (out / f).is_file(), f
    qsf = (out / "brfcore_core.qsf").read_text()
    assert "set_global_assignment -name DEVICE 5SGXEA7N2F45C2" in qsf
    assert 'set_global_assignment -name FAMILY "Stratix V"' in qsf
    assert "set_global_assignment -name TOP_LEVEL_ENTITY brfcore_core" in qsf
    virtual = set(re.findall(r"VIRTUAL_PIN ON -to (\S+)", qsf))
    assert "i__valid" in virtual and "o__payload[0]" in virtual and "rst" in virtual
    assert "clk" not in virtual
    sdc = (out / "brfcore_core.sdc").read_text()
    assert "create_clock -name pixel_clk" in sdc and "create_clock -name clk" in sdc
    assert "set_clock_groups -asynchronous" in sdc
    v = (out / "brfcore_core.v").read_text()
    assert re.search(r"^module brfcore_core\(", v, re.M)
    script = (out / "build_brfcore_core.sh").read_text()
    for tool in ("quartus_map", "quartus_fit", "quartus_asm", "quartus_sta"):
        assert f"{tool}" in script and "--rev=brfcore_core brfcore_core" in script


# -- _hw.tcl ----------------------------------------------------------------------

def _mm(address, data, *, burst=0, pipelined=False):
    """An Avalon-MM interface as its master sees it."""
    members = {"address": Out(address), "read": Out(1), "write": Out(1),
               "writedata": Out(data), "readdata": In(data), "waitrequest": In(1)}
    if burst:
        members.update(burstcount=Out(burst))
    if pipelined:
        members.update(readdatavalid=In(1))
    return wiring.Signature(members)


# a video sink in a pixel domain, a CSR slave, a memory master, a result source
# and an interrupt
_EXAMPLE = wiring.Signature({
    "video": In(wiring.Signature({"data": Out(8), "valid": Out(1), "ready": In(1),
                                  "startofpacket": Out(1), "endofpacket": Out(1)})),
    "csr": In(_mm(4, 32)),
    "mem": Out(_mm(30, 64, burst=8, pipelined=True)),
    "result": Out(stream.Signature(12)),
    "irq": Out(1),
})


class _Example(wiring.Component):
    """_EXAMPLE, with some logic so that every port is in the Verilog."""

    def __init__(self):
        super().__init__(_EXAMPLE)

    def elaborate(self, platform):
        m = Module()
        m.d.pixel += self.video.ready.eq(~self.video.ready)
        m.d.sync += [self.irq.eq(self.csr.write), self.mem.read.eq(self.mem.readdatavalid),
                     self.csr.readdata.eq(self.mem.readdata[:32]),
                     self.result.valid.eq(self.result.ready)]
        return m


def _parse_hw_tcl(text):
    interfaces, ports, props = {}, {}, {}
    for f in map(str.split, text.splitlines()):
        if f[:1] == ["add_interface"]:
            interfaces[f[1]] = (f[2], f[3])
        elif f[:1] == ["add_interface_port"]:
            ports[f[2]] = (f[1], f[3], f[4], int(f[5]))     # port: interface, role, dir, width
        elif f[:1] == ["set_interface_property"]:
            props[f[1], f[2]] = f[3]
    return interfaces, ports, props


def test_hw_tcl_interfaces_from_the_signature():
    example = _Example()
    text = hw_tcl_text(example, "example", files=["example.v"], clock_of={"video": "pixel"},
                       properties={"csr": {"readLatency": 2}})
    interfaces, ports, props = _parse_hw_tcl(text)
    assert interfaces == {
        "clock": ("clock", "end"), "reset": ("reset", "end"),
        "pixel_clock": ("clock", "end"), "pixel_reset": ("reset", "end"),
        "video": ("avalon_streaming", "end"), "csr": ("avalon", "end"),
        "mem": ("avalon", "start"), "result": ("avalon_streaming", "start"),
        "irq": ("conduit", "end")}
    assert ports["video__startofpacket"] == ("video", "startofpacket", "Input", 1)
    assert ports["video__ready"] == ("video", "ready", "Output", 1)
    assert ports["csr__waitrequest"] == ("csr", "waitrequest", "Output", 1)
    assert ports["mem__burstcount"] == ("mem", "burstcount", "Output", 8)
    assert ports["mem__readdatavalid"] == ("mem", "readdatavalid", "Input", 1)
    assert ports["mem__waitrequest"] == ("mem", "waitrequest", "Input", 1)
    assert ports["result__payload"] == ("result", "data", "Output", 12)
    assert ports["pixel_clk"] == ("pixel_clock", "clk", "Input", 1)
    assert props["video", "associatedClock"] == "pixel_clock"
    assert props["csr", "associatedClock"] == "clock"
    assert props["csr", "readLatency"] == "2" and props["mem", "addressUnits"] == "SYMBOLS"
    assert "set_fileset_property QUARTUS_SYNTH TOP_LEVEL example" in text
    assert "add_fileset_file example.v VERILOG PATH example.v TOP_LEVEL_FILE" in text

    # every port of the description is a port of the Verilog, same direction and width
    v = verilog.convert(example, name="example")
    declared = {}
    for direction, width, name in re.findall(r"^\s*(input|output)\s+(?:wire\s+|reg\s+)?"
                                             r"(?:\[(\d+):0\]\s+)?(\w+);", v, re.M):
        declared[name] = ("Input" if direction == "input" else "Output",
                          int(width) + 1 if width else 1)
    assert {p: (d, w) for p, (_, _, d, w) in ports.items()} == declared


def test_hw_tcl_rejects_unknown_interfaces_and_domains():
    example = _EXAMPLE.create()             # only described: an interface, not a component
    with pytest.raises(ValueError, match="no interface 'vid' in example"):
        hw_tcl_text(example, "example", files=["example.v"], clock_of={"vid": "pixel"})
    with pytest.raises(ValueError, match="interface 'video' is in domain 'pixel'"):
        hw_tcl_text(example, "example", files=["example.v"], clock_of={"video": "pixel"},
                    domains=["sync"])


# -- memory images ----------------------------------------------------------------

def _signed(words, width, lanes=1):
    out = []
    for w in words:
        for lane in range(lanes):
            v = (w >> (lane * width)) & ((1 << width) - 1)
            out.append(v - (1 << width) if v >> (width - 1) else v)
    return out


def _classifier(params, rows, seed):
    rng = np.random.default_rng(seed)
    lo, hi = params.coef_range
    b_lo, b_hi = params.bias_range
    return QuantizedClassifier(rng.integers(lo, hi + 1, (rows, params.feature_len)),
                               rng.integers(b_lo, b_hi + 1, rows), np.arange(rows))


@pytest.mark.parametrize("rows, macs", [(10, 20), (2, 7)])
def test_memory_images_round_trip(tmp_path, rows, macs):
    params = CoreParams(macs=macs)
    dictionary = default_dictionary()
    model = _classifier(params, rows, seed=rows)
    write_memory_images(tmp_path, params, dictionary=dictionary, classifier=model)
    for stem in ("brfcore_dictionary", "brfcore_coefs", "brfcore_biases"):
        mif_words, _ = read_mif(tmp_path / f"{stem}.mif")
        assert mif_words == read_hex(tmp_path / f"{stem}.hex"), stem

    words, width = read_mif(tmp_path / "brfcore_dictionary.mif")
    assert width == 16 and words == [int(f) for f in dictionary.fields]

    groups = -(-params.feature_len // macs)
    coef_words, coef_width = read_mif(tmp_path / "brfcore_coefs.mif")
    assert coef_width == macs * params.coef_bits and len(coef_words) == params.num_classes * groups
    lanes = np.array(_signed(coef_words, params.coef_bits, macs)).reshape(params.num_classes, -1)
    assert (lanes[:rows, :params.feature_len] == model.coefs).all()
    assert not lanes[:, params.feature_len:].any() and not lanes[rows:].any()
    bias_words, bias_width = read_mif(tmp_path / "brfcore_biases.mif")
    assert bias_width == params.bias_bits
    assert _signed(bias_words, bias_width) == list(model.bias) + [0] * (params.num_classes - rows)


def test_mif_text_and_hex_addresses(tmp_path):
    write_mif(tmp_path / "a.mif", [1, 0xABC, 7], 12, comment="three words")
    text = (tmp_path / "a.mif").read_text()
    assert text.startswith("-- three words\nWIDTH=12;\nDEPTH=3;")
    assert "\t1 : ABC;" in text and text.rstrip().endswith("END;")
    (tmp_path / "b.hex").write_text("// sparse\n@2 0a 0b\n1f // tail\n")
    assert read_hex(tmp_path / "b.hex") == [0, 0, 10, 11, 31]
    write_hex(tmp_path / "c.hex", [5, 6], 4)
    assert read_hex(tmp_path / "c.hex") == [5, 6]
    with pytest.raises(ValueError, match="a word is out of range: allowed 0..2\\^4-1"):
        write_hex(tmp_path / "d.hex", [16], 4)


def test_classifier_images_match_the_classifier_layout(params):
    model = _classifier(params, 3, seed=1)
    images = classifier_images(model, params.replace(macs=400))   # one word per row
    words, width = images["coefs"]
    assert width == 400 * params.coef_bits
    assert _signed(words[:3], params.coef_bits, 400) == model.coefs.ravel().tolist()


_SYNCHRONIZER_STUB = """
module altera_std_synchronizer_bundle #(parameter width = 1, parameter depth = 3)
    (input clk, input reset_n, input [width-1:0] din, output [width-1:0] dout);
  assign dout = din;
endmodule
module altera_std_synchronizer #(parameter depth = 3)
    (input clk, input reset_n, input din, output dout);
  assign dout = din & reset_n;
endmodule
"""


def test_quartus_tree_of_the_video_input_compiles_and_has_two_clocks(tmp_path):
    from brfcore.hdl.video_input import VideoInput
    out = write_quartus_tree(VideoInput(SMALL), tmp_path, name="video_input",
                             clock_of={"i": "pixel"})
    v = (out / "video_input.v").read_text()
    assert "altera_std_synchronizer_bundle" in v           # Intel's synchronizers, with SDC
    # (their stubs here only let Icarus check the rest of the Verilog)
    (tmp_path / "stub.v").write_text(_SYNCHRONIZER_STUB)
    subprocess.run(["iverilog", "-g2012", "-o", str(tmp_path / "a.out"), "-s", "video_input",
                    str(out / "video_input.v"), str(tmp_path / "stub.v")], check=True)
    interfaces, ports, props = _parse_hw_tcl((out / "video_input_hw.tcl").read_text())
    assert ports["pixel_clk"] == ("pixel_clock", "clk", "Input", 1)
    assert props["i", "associatedClock"] == "pixel_clock" and props["o", "associatedClock"] == "clock"
    virtual = set(re.findall(r"VIRTUAL_PIN ON -to (\S+)", (out / "video_input.qsf").read_text()))
    assert {"rst", "pixel_rst", "i__data[0]"} <= virtual and not {"clk", "pixel_clk"} & virtual


@pytest.mark.parametrize("rows", [None, 2])
def test_core_project_holds_the_tree_and_the_classifier(tmp_path, rows):
    """The memory images hold the given class matrix, or zeros without one."""
    from brfcore.hdl.core import Core
    params = CoreParams(max_width=64, max_height=48, num_classes=2)
    dictionary = default_dictionary()
    model = None if rows is None else random_classifier(params, 5, rows)
    out, images, kept = write_core_project(Core(params, dictionary=dictionary),
                                           tmp_path / "q", dictionary=dictionary,
                                           classifier=model, core_mhz=200)
    assert kept is model
    assert {p.name for p in images} == {f"brfcore_{s}.{e}" for s in
                                        ("dictionary", "coefs", "biases") for e in ("mif", "hex")}
    assert "set CORE_CLOCK_MHZ 200 }" in (out / "brfcore_core.sdc").read_text()
    _, _, props = _parse_hw_tcl((out / "brfcore_core_hw.tcl").read_text())
    assert props["csr", "readLatency"] == "0"         # readdatavalid: variable latency
    assert props["csr", "maximumPendingReadTransactions"] == str(READ_LATENCY)
    for key, (words, width) in classifier_images(model, params).items():
        assert read_hex(out / "mem" / f"brfcore_{key}.hex") == words
        assert any(words) == (model is not None)


def _verilog_memory(verilog, name):
    """(words, width) of the one memory `name` of a Verilog text: its initial values."""
    (width, last), = re.findall(rf"reg \[(\d+):0\] {name} \[(\d+):0\];", verilog)
    words = [0] * (int(last) + 1)
    for address, bits, value in re.findall(rf"{name}\[(\d+)\] = (\d+)'h([0-9a-fA-F]+);",
                                           verilog):
        assert int(bits) == int(width) + 1
        words[int(address)] = int(value, 16)
    return words, int(width) + 1


def test_core_project_images_follow_the_core_macs(tmp_path):
    """A core built for 10 MACs gets class-matrix images of 10 MACs (G = 32 in
    N = 4 words of 100 bits a row, 8 zero lanes in the last), equal to what its
    Classifier's RAMs are initialised with in the core's Verilog."""
    from brfcore.hdl.core import Core
    params = CORE_SMALL.replace(macs=10)
    dictionary, model = random_dictionary(params, 1), random_classifier(params, 2, rows=2)
    out, _, _ = write_core_project(Core(params, dictionary=dictionary, model=model),
                                   tmp_path / "q", dictionary=dictionary, classifier=model)
    verilog = (out / "brfcore_core.v").read_text()
    coefs, coefs_width = read_mif(out / "mem" / "brfcore_coefs.mif")
    assert coefs_width == 10 * params.coef_bits and len(coefs) == params.num_classes * 4
    assert (coefs, coefs_width) == _verilog_memory(verilog, "coefs")
    assert read_mif(out / "mem" / "brfcore_biases.mif") == _verilog_memory(verilog, "biases")
    lanes = np.array(_signed(coefs, params.coef_bits, 10)).reshape(params.num_classes, 40)
    assert (lanes[:2, :32] == model.coefs).all()
    assert not lanes[:, 32:].any() and not lanes[2:].any()      # past G, past the model
