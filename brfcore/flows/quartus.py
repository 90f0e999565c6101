"""Outputs for the Intel FPGA flow: timing constraints, a Quartus project tree,
a Platform Designer component, memory initialization files.

- `sdc_text`: the core's two clocks (pixel, core) as parameters, the clock
  groups of the crossing, derive_clock_uncertainty. constraints/brfcore_core.sdc
  is its output for the defaults.
- `qsf_text`: a stand-alone project for device 5SGXEA7N2F45C2 (Stratix V);
  constraints/brfcore_core.qsf is its output for the defaults.
- `write_quartus_tree`: `amaranth.vendor.IntelPlatform` with `do_build=False`:
  .qsf, .sdc, .v and the build scripts of a top whose ports are the
  component's signature (no pins: the core is an IP; every port but the
  clocks is a virtual pin, so it compiles and is timed on its own), and its
  `_hw.tcl`.
- `hw_tcl_text`: a Platform Designer component from a wiring signature.
- `write_core_project`: the IP core's tree (`write_quartus_tree`) with its
  memory images, the default classifier loaded (what `brfcore quartus` and the
  demo write).
- `write_mif` / `write_hex` and their readers; `dictionary_image`,
  `classifier_images`: the contents of the dictionary and class-matrix RAMs.

Clock and reset ports follow Amaranth's names: `clk` / `rst` for the sync
domain, `<domain>_clk` / `<domain>_rst` for the others (`pixel_clk`).
"""

from pathlib import Path
from typing import NamedTuple

from amaranth.hdl import Fragment, Value, ValueCastable
# Amaranth 0.5 has no public name for a port's direction: Fragment.prepare
# takes {name: (value, PortDirection)} and verilog.convert / rtlil.convert build
# that dict from a signature with this same private enum (amaranth/back/
# verilog.py). brfcore's only import from a private Amaranth module.
from amaranth.hdl._ir import PortDirection
from amaranth.lib import wiring
from amaranth.vendor import IntelPlatform

from ..hdl.classifier import class_matrix_init
from ..hdl.layouts import coef_word_layout, pack
from ..outputs import write_text
from ..registers import READ_LATENCY

__all__ = ["PIXEL_MHZ", "CORE_MHZ", "DEVICE", "FAMILY", "sdc_text", "qsf_text",
           "write_quartus_tree", "hw_tcl_text", "signature_ports", "write_mif", "read_mif",
           "write_hex", "read_hex", "dictionary_image", "classifier_images",
           "write_memory_images", "write_core_project"]

# 640 x 512 at 50 Hz is 16.4 Mpixel/s; 20 MHz leaves the blanking (paper, Table 3).
PIXEL_MHZ = 20.0
# The paper's fastest clock, 15 x the pixel clock, at which its Stratix V design
# ran summation and classification; our core runs everything in one clock, and
# the paper's detection load (20,000 windows a frame) needs the fastest one.
CORE_MHZ = 300.0
DEVICE, FAMILY = "5SGXEA7N2F45C2", "Stratix V"
CONSTRAINTS = Path(__file__).resolve().parents[2] / "constraints"     # the repository's


def _clock_port(domain):
    return "clk" if domain == "sync" else f"{domain}_clk"


def _reset_port(domain):
    return "rst" if domain == "sync" else f"{domain}_rst"


# -- timing constraints ----------------------------------------------------------

def sdc_text(*, pixel_mhz=PIXEL_MHZ, core_mhz=CORE_MHZ, name="brfcore_core"):
    """The SDC of the core: pixel_clk and clk, asynchronous to each other."""
    for label, mhz in (("pixel_mhz", pixel_mhz), ("core_mhz", core_mhz)):
        if isinstance(mhz, bool) or not isinstance(mhz, (int, float)) or not 0 < mhz <= 1000:
            raise ValueError(f"{label} = {mhz!r} is out of range: allowed 0 < MHz <= 1000")
    return f"""\
# Timing constraints of {name}, the whole core (brfcore.flows.quartus.sdc_text).
#
# Two clocks with no phase relation; set PIXEL_CLOCK_MHZ or CORE_CLOCK_MHZ
# before this file is read to change them.
#  pixel_clk  the video input (Avalon-ST sink): {pixel_mhz:g} MHz, the paper's pixel
#             clock for 640 x 512 at 50 Hz (16.4 Mpixel/s and the blanking).
#  clk        everything else: {core_mhz:g} MHz, the paper's fastest clock (15 x the
#             pixel clock, summation and classification).
# The clocks meet only in the video input: an AsyncFIFO (Gray-coded pointers)
# and toggle handshakes, each through a synchronizer. No path is timed
# between the two groups.
if {{![info exists PIXEL_CLOCK_MHZ]}} {{ set PIXEL_CLOCK_MHZ {pixel_mhz:g} }}
if {{![info exists CORE_CLOCK_MHZ]}} {{ set CORE_CLOCK_MHZ {core_mhz:g} }}
create_clock -name pixel_clk -period [expr {{1000.0 / $PIXEL_CLOCK_MHZ}}] [get_ports {{pixel_clk}}]
create_clock -name clk -period [expr {{1000.0 / $CORE_CLOCK_MHZ}}] [get_ports {{clk}}]
derive_clock_uncertainty
set_clock_groups -asynchronous -group [get_clocks {{pixel_clk}}] -group [get_clocks {{clk}}]
"""


def qsf_text(*, name="brfcore_core", device=DEVICE, family=FAMILY, verilog=None, sdc=None):
    """A stand-alone Quartus project: device, top, sources, constraints."""
    verilog, sdc = verilog or f"{name}.v", sdc or f"{name}.sdc"
    return f"""\
# Quartus settings of {name} on its own (brfcore.flows.quartus.qsf_text).
# write_quartus_tree adds a VIRTUAL_PIN assignment for every port but the
# clocks, so that the core fits and is timed outside a system.
set_global_assignment -name FAMILY "{family}"
set_global_assignment -name DEVICE {device}
set_global_assignment -name TOP_LEVEL_ENTITY {name}
set_global_assignment -name VERILOG_FILE {verilog}
set_global_assignment -name SDC_FILE {sdc}
set_global_assignment -name PROJECT_OUTPUT_DIRECTORY output_files
set_global_assignment -name OPTIMIZATION_MODE "HIGH PERFORMANCE EFFORT"
"""


# -- Quartus project tree --------------------------------------------------------

def signature_ports(component):
    """{verilog name: (signal, direction)} of a component, as verilog.convert names
    them (and with its directions: an Out member nothing drives is still an
    output, which a port list without directions would make an input)."""
    ports = {}
    for path, member, value in component.signature.flatten(component):
        if isinstance(value, ValueCastable):
            value = value.as_value()
        direction = PortDirection.Input if member.flow == wiring.In else PortDirection.Output
        ports["__".join(map(str, path))] = (value, direction)
    return ports


class _CorePlatform(IntelPlatform):
    """IntelPlatform for a core with no pins: the top's ports are the
    component's signature, the clocks and resets of its domains come as ports
    `clk` / `rst`, `<domain>_clk` / `<domain>_rst`, and every port but the
    clocks is a virtual pin."""

    device, package, speed, suffix = "5SGXEA7", "N2F45", "C2", ""    # 5SGXEA7N2F45C2
    resources, connectors = [], []

    def prepare(self, elaboratable, name="top", *, add_settings="", **kwargs):
        self._prepared = True
        fragment = Fragment.get(elaboratable, self)
        self._design = fragment.prepare(signature_ports(elaboratable), hierarchy=(name,))
        self.domains = sorted(self._design.fragment.domains, key=lambda d: d != "sync")
        pins = [(port, len(value)) for port, (value, _) in signature_ports(elaboratable).items()]
        pins += [(_reset_port(d), 1) for d in self.domains]
        lines = [add_settings] + [
            f"set_instance_assignment -name VIRTUAL_PIN ON -to {bit}"
            for port, width in pins
            for bit in ([port] if width == 1 else [f"{port}[{n}]" for n in range(width)])]
        return self.toolchain_prepare(self._design, name, add_settings="\n".join(lines),
                                      **kwargs)

    def iter_port_constraints_bits(self):
        return iter(())                   # no pin locations: an IP core


def write_quartus_tree(component, out_dir, name="brfcore_core", *, pixel_mhz=PIXEL_MHZ,
                       core_mhz=CORE_MHZ, clock_of=None, properties=None):
    """Write a Quartus project of `component` (top module `name`) to `out_dir`:
    {name}.qsf, {name}.sdc, {name}.v, build_{name}.sh / .bat / .json (quartus_map,
    fit, asm, sta: `sh build_{name}.sh` with Quartus on PATH, or
    AMARANTH_ENV_QUARTUS naming its environment script), and {name}_hw.tcl
    (clock_of, properties: see hw_tcl_text). Returns the directory."""
    out_dir = Path(out_dir)
    platform = _CorePlatform()
    plan = platform.build(
        component, name=name, build_dir=str(out_dir), do_build=False,
        add_settings="\n".join([f'set_global_assignment -name FAMILY "{FAMILY}"',
                                f"set_global_assignment -name SDC_FILE {name}.sdc",
                                'set_global_assignment -name OPTIMIZATION_MODE '
                                '"HIGH PERFORMANCE EFFORT"']),
        add_constraints=sdc_text(pixel_mhz=pixel_mhz, core_mhz=core_mhz, name=name))
    plan.extract(str(out_dir))
    write_text(out_dir / f"{name}_hw.tcl", hw_tcl_text(
        component, name, files=[f"{name}.v"], clock_of=clock_of, properties=properties,
        domains=platform.domains))
    return out_dir


# -- Platform Designer component -------------------------------------------------

_ST_ROLES = {"data", "payload", "valid", "ready", "startofpacket", "endofpacket", "empty",
             "channel", "error"}
_MM_ROLES = {"address", "read", "write", "readdata", "writedata", "byteenable",
             "waitrequest", "readdatavalid", "burstcount", "chipselect", "response",
             "writeresponsevalid", "beginbursttransfer", "lock", "debugaccess"}


def _interfaces(component):
    """[(interface, kind, end/start, [(role, port, Input/Output, width)])] by naming:
    valid + data (or payload): avalon_streaming, address + read/write: avalon,
    anything else: a conduit. Sink / slave when valid / address is an input."""
    groups = {}
    for path, member, value in component.signature.flatten(component):
        role = "_".join(map(str, path[1:])) or str(path[0])
        direction = "Input" if member.flow == wiring.In else "Output"
        width = len(Value.cast(value))
        groups.setdefault(str(path[0]), []).append(
            (role, "__".join(map(str, path)), direction, width))
    result = []
    for name, ports in groups.items():
        roles = {role: direction for role, _, direction, _ in ports}
        if "valid" in roles and roles.keys() & {"data", "payload"} and roles.keys() <= _ST_ROLES:
            kind, key = "avalon_streaming", "valid"
        elif "address" in roles and roles.keys() & {"read", "write"} and roles.keys() <= _MM_ROLES:
            kind, key = "avalon", "address"
        else:
            kind, key = "conduit", None
        end = "end" if key is None or roles[key] == "Input" else "start"
        result.append((name, kind, end, ports))
    return result


def _properties(kind, end, ports):
    roles = {role: width for role, _, _, width in ports}
    if kind == "avalon_streaming":
        data = roles.get("data", roles.get("payload"))
        return {"dataBitsPerSymbol": data, "readyLatency": 0, "maxChannel": 0,
                "firstSymbolInHighOrderBits": "true"}
    if kind == "avalon" and end == "end":
        variable = "readdatavalid" in roles
        return {"addressUnits": "WORDS", "bitsPerSymbol": 8, "burstcountUnits": "WORDS",
                "readLatency": 0 if variable or "waitrequest" in roles else 1,
                "maximumPendingReadTransactions": 1 if variable else 0,
                "timingUnits": "Cycles", "readWaitTime": 0, "writeWaitTime": 0}
    if kind == "avalon":
        return {"addressUnits": "SYMBOLS", "bitsPerSymbol": 8, "burstcountUnits": "WORDS",
                "doStreamReads": "false", "doStreamWrites": "false",
                "linewrapBursts": "false", "readLatency": 0}
    return {}


def hw_tcl_text(component, name, *, files, clock_of=None, properties=None, domains=None,
                version="1.0", group="brfcore",
                description="brfcore vision core (Amaranth HDL)"):
    """A Platform Designer component (`{name}_hw.tcl`) for `component`.

    files: HDL files, relative to the _hw.tcl, the first holding module `name`.
    clock_of: {interface: domain} for interfaces outside the sync domain.
    properties: {interface: {property: value}} to override the defaults (a
    slave's readLatency, a stream's dataBitsPerSymbol, ...).
    domains: the clock domains with clock and reset ports; None: sync and
    those of clock_of.
    """
    clock_of, properties = clock_of or {}, properties or {}
    interfaces = _interfaces(component)
    names = {n for n, *_ in interfaces}
    for iface in list(clock_of) + list(properties):
        if iface not in names:
            raise ValueError(f"no interface {iface!r} in {name}: it has {sorted(names)}")
    if domains is None:
        domains = ["sync"] + sorted({d for d in clock_of.values() if d != "sync"})
    for iface, d in clock_of.items():
        if d not in domains:
            raise ValueError(f"interface {iface!r} is in domain {d!r}, which {name} "
                             f"does not have: it has {list(domains)}")
    clock = {d: "clock" if d == "sync" else f"{d}_clock" for d in domains}
    reset = {d: "reset" if d == "sync" else f"{d}_reset" for d in domains}

    out = [f"# Platform Designer component {name} (brfcore.flows.quartus.hw_tcl_text).",
           "package require -exact qsys 16.1", ""]
    out += [f"set_module_property {k} {v}" for k, v in [
        ("NAME", name), ("VERSION", version), ("DISPLAY_NAME", name), ("GROUP", group),
        ("DESCRIPTION", f'"{description}"'), ("AUTHOR", "brfcore"),
        ("INSTANTIATE_IN_SYSTEM_MODULE", "true"), ("EDITABLE", "false"),
        ("INTERNAL", "false"), ("OPAQUE_ADDRESS_MAP", "true")]]
    for fileset, kind in (("QUARTUS_SYNTH", "QUARTUS_SYNTH"), ("SIM_VERILOG", "SIM_VERILOG")):
        out += ["", f'add_fileset {fileset} {kind} "" ""',
                f"set_fileset_property {fileset} TOP_LEVEL {name}"]
        out += [f"add_fileset_file {f} VERILOG PATH {f}" + (" TOP_LEVEL_FILE" if n == 0 else "")
                for n, f in enumerate(files)]
    for d in domains:
        out += ["", f"add_interface {clock[d]} clock end",
                f"set_interface_property {clock[d]} clockRate 0",
                f"add_interface_port {clock[d]} {_clock_port(d)} clk Input 1",
                f"add_interface {reset[d]} reset end",
                f"set_interface_property {reset[d]} associatedClock {clock[d]}",
                f"set_interface_property {reset[d]} synchronousEdges BOTH",
                f"add_interface_port {reset[d]} {_reset_port(d)} reset Input 1"]
    for iface, kind, end, ports in interfaces:
        d = clock_of.get(iface, "sync")
        props = {"associatedClock": clock[d], "associatedReset": reset[d],
                 **_properties(kind, end, ports), **properties.get(iface, {})}
        out += ["", f"add_interface {iface} {kind} {end}"]
        out += [f"set_interface_property {iface} {k} {v}" for k, v in props.items()]
        for role, port, direction, width in ports:
            role = "data" if kind == "avalon_streaming" and role == "payload" else role
            out.append(f"add_interface_port {iface} {port} {role} {direction} {width}")
    return "\n".join(out) + "\n"


# -- memory initialization files -------------------------------------------------

def _check_words(words, width):
    words = [int(w) for w in words]
    if not words:
        raise ValueError("a memory image needs at least one word")
    if any(not 0 <= w < 1 << width for w in words):
        raise ValueError(f"a word is out of range: allowed 0..2^{width}-1")
    return words


def write_mif(path, words, width, *, comment=""):
    """An Intel Memory Initialization File: WIDTH, DEPTH, hex addresses and data."""
    words = _check_words(words, width)
    digits = -(-width // 4)
    lines = [f"-- {line}" for line in comment.splitlines()]
    lines += [f"WIDTH={width};", f"DEPTH={len(words)};", "", "ADDRESS_RADIX=HEX;",
              "DATA_RADIX=HEX;", "", "CONTENT BEGIN"]
    lines += [f"\t{a:X} : {w:0{digits}X};" for a, w in enumerate(words)]
    lines += ["END;"]
    write_text(path, "\n".join(lines) + "\n")


def read_mif(path):
    """(words, width) of a .mif written by write_mif (hex radix, one word a line)."""
    text = "\n".join(line.split("--")[0] for line in Path(path).read_text().splitlines())
    head, body = text.split("CONTENT BEGIN")
    fields = dict(part.strip().split("=") for part in head.split(";") if "=" in part)
    width, depth = int(fields["WIDTH"]), int(fields["DEPTH"])
    words = [0] * depth
    for entry in body.split("END;")[0].split(";"):
        if entry.strip():
            address, value = entry.split(":")
            words[int(address, 16)] = int(value, 16)
    return words, width


def write_hex(path, words, width, *, comment=""):
    """A $readmemh file: one hex word a line from address 0."""
    words = _check_words(words, width)
    digits = -(-width // 4)
    lines = [f"// {line}" for line in comment.splitlines()]
    write_text(path, "\n".join(lines + [f"{w:0{digits}x}" for w in words]) + "\n")


def read_hex(path):
    """The words of a $readmemh file (comments, blank lines and @address allowed)."""
    words, address = {}, 0
    for line in Path(path).read_text().splitlines():
        for token in line.split("//")[0].split():
            if token.startswith("@"):
                address = int(token[1:], 16)
            else:
                words[address] = int(token.replace("_", ""), 16)
                address += 1
    return [words.get(a, 0) for a in range(max(words) + 1)] if words else []


def dictionary_image(dictionary):
    """(words, width): field k at address k, T bits (docs/spec.md section 7)."""
    return [int(f) for f in dictionary.fields], dictionary.patch_size ** 2


def classifier_images(model, params):
    """{"coefs": (words, width), "biases": (words, width)} of the Classifier's RAMs
    for `params` (its macs: build them with the params of the core they are for):
    hdl.classifier.class_matrix_init packed as the RAM words are, coefficient
    word j*N + n holding C[j, n*macs ..] (lane 0 in the low bits, two's
    complement), bias word j holding b[j]; rows past the model are zero."""
    coef_words, biases = class_matrix_init(params, model)
    layout = coef_word_layout(params)
    mask_b = (1 << params.bias_bits) - 1
    return {"coefs": ([pack(layout, word) for word in coef_words],
                      layout.size),
            "biases": ([b & mask_b for b in biases], params.bias_bits)}


def write_memory_images(out_dir, params, *, dictionary, classifier=None):
    """brfcore_dictionary, brfcore_coefs and brfcore_biases as .mif and .hex (the
    class matrix of `classifier`, or of zeros when it is None), laid out for
    `params`: pass the params of the core they initialise (core.params)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    images = {"brfcore_dictionary": dictionary_image(dictionary.check(params))}
    for key, image in classifier_images(classifier, params).items():
        images[f"brfcore_{key}"] = image
    for stem, (words, width) in images.items():
        note = f"{stem}: {len(words)} words of {width} bits (brfcore.flows.quartus)"
        write_mif(out_dir / f"{stem}.mif", words, width, comment=note)
        write_hex(out_dir / f"{stem}.hex", words, width, comment=note)
    return sorted(out_dir.glob("brfcore_*.*"))


class CoreProject(NamedTuple):
    directory: Path
    images: list            # the memory image files
    classifier: object      # the model.classify.QuantizedClassifier in them, or None


def write_core_project(core, out_dir, *, dictionary, classifier=None, pixel_mhz=PIXEL_MHZ,
                       core_mhz=CORE_MHZ):
    """The Quartus tree of the IP core `core` (an hdl.core.Core) in `out_dir`,
    its csr a pipelined slave of variable latency (readdatavalid) with
    READ_LATENCY reads pending and its video sink on the pixel clock, with the
    memory images in out_dir/mem, laid out for core.params (its macs): the
    dictionary, and the class matrix of `classifier` (a QuantizedClassifier;
    None: J rows of zeros, to be loaded at run time). Returns a CoreProject."""
    out = write_quartus_tree(core, out_dir, pixel_mhz=pixel_mhz, core_mhz=core_mhz,
                             clock_of={"video": "pixel"},
                             properties={"csr": {"readLatency": 0,
                                                     "maximumPendingReadTransactions":
                                                     READ_LATENCY}})
    images = write_memory_images(out / "mem", core.params, dictionary=dictionary,
                                 classifier=classifier)
    return CoreProject(out, images, classifier)
