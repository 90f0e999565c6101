"""The register map: its layout from CoreParams, its checks, and its generated forms."""

import subprocess
from pathlib import Path

import pytest

from brfcore import CoreParams
from brfcore.registers import (MAGIC, Access, Field, Register, RegisterMap, Window, Dim,
                               check_layout, main, render_c_header, render_markdown)

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path, render", [("docs/registers.md", render_markdown),
                                          ("include/brfcore_regs.h", render_c_header)])
def test_checked_in_files_are_generated(path, render):
    assert (ROOT / path).read_text() == render(CoreParams()), \
        f"{path} is stale: python -m brfcore.registers --help"


def test_script_writes_the_same_text(tmp_path, capsys):
    main(["--markdown"])
    assert capsys.readouterr().out == render_markdown()
    main(["--c-header", "-o", str(tmp_path / "h.h")])
    assert (tmp_path / "h.h").read_text() == render_c_header()


def test_default_map():
    rmap = RegisterMap(CoreParams())
    assert rmap.offset("ID_MAGIC") == 0 and rmap.register("ID_MAGIC").reset == MAGIC
    assert rmap.offset("CONTROL") == 0x40
    assert rmap.mask("CONTROL", "ENABLE") == 1 and rmap.shift("FRAME_SIZE", "HEIGHT") == 16
    assert rmap.register("FRAME_SIZE").reset == 512 << 16 | 640
    assert rmap.register("ID_NUM_FIELDS").reset == 100
    assert rmap.register("ID_SPARSITY").reset == 4 << 16 | 8        # m = 8 / 2^4
    offsets = [r.offset for r in rmap.registers]
    assert all(o % 4 == 0 for o in offsets) and len(set(offsets)) == len(offsets)
    assert all(w.offset % w.size == 0 for w in rmap.windows)
    assert rmap.span == 0x10000 and rmap.address_bits == 14


def test_encode_decode():
    rmap = RegisterMap()
    word = rmap.encode("REQUEST_START", ROW=511, COL=639)
    assert word == 511 << 16 | 639
    assert rmap.decode("REQUEST_START", word) == {"ROW": 511, "COL": 639}


def test_windows_follow_the_parameters():
    small = RegisterMap(CoreParams(num_fields=8, num_classes=3))
    big = RegisterMap(CoreParams(num_fields=100, num_classes=10))
    assert small.window("DICT").size == 8 * 4 and big.window("DICT").size == 128 * 4
    coef = big.window("CLASS_COEF")              # J rows of 4K coefficients, row stride 2^9
    assert [(d.count, d.stride) for d in coef.dims] == [(10, 512), (400, 1)]
    assert coef.address(2, 5) == coef.offset + 4 * (2 * 512 + 5)
    assert small.window("RESULT_FV").dims[0].count == 32
    wide = RegisterMap(CoreParams(patch_size=7, bias_bits=36))       # T = 49, 36-bit bias
    assert wide.window("DICT").words == 2 and wide.window("DICT").dims[0].stride == 2
    assert wide.window("CLASS_BIAS").words == 2
    assert wide.window("DICT").address(3, word=1) == wide.offset("DICT") + 4 * 7
    field = RegisterMap(CoreParams(max_width=4096)).field("FRAME_SIZE", "WIDTH")
    assert field.width == 13 and field.reset == 4096
    with pytest.raises(ValueError, match="field = 8 is out of range"):
        small.window("DICT").address(8)


def _reg(name, offset, *fields):
    return Register(name, offset, Access.RW, tuple(fields))


def test_overlaps_raise():
    a = _reg("A", 0x40, Field("X", 0, 8))
    with pytest.raises(ValueError, match="register B at 0x40 overlaps register A"):
        check_layout([a, _reg("B", 0x40, Field("X", 0, 8))], [])
    window = Window("W", 0x100, 0x100, Access.WO, (Dim("i", 64, 1),), 1, 8)
    with pytest.raises(ValueError, match="register B at 0x180 overlaps window W"):
        check_layout([a, _reg("B", 0x180, Field("X", 0, 8))], [window])
    with pytest.raises(ValueError, match="window V at 0x180 overlaps window W"):
        check_layout([a], [window, Window("V", 0x180, 0x80, Access.WO, (), 1, 8)])
    with pytest.raises(ValueError, match="field A.Y overlaps"):
        check_layout([_reg("A", 0, Field("X", 0, 8), Field("Y", 7, 2))], [])
    with pytest.raises(ValueError, match="outside bits 31..0"):
        check_layout([_reg("A", 0, Field("X", 30, 4))], [])
    with pytest.raises(ValueError, match="does not fit"):
        check_layout([_reg("A", 0, Field("X", 0, 4, reset=16))], [])
    with pytest.raises(ValueError, match="not word aligned"):
        check_layout([_reg("A", 2, Field("X", 0, 4))], [])
    with pytest.raises(ValueError, match="not aligned"):
        check_layout([], [Window("W", 0x140, 0x100, Access.WO, (), 1, 8)])
    with pytest.raises(ValueError, match="A is defined 2 times"):
        check_layout([a, _reg("A", 0x44, Field("X", 0, 8))], [])
    with pytest.raises(ValueError, match="overlaps"):
        RegisterMap(registers=[a, _reg("B", 0x40, Field("X", 0, 1))], windows=[])


@pytest.mark.parametrize("params", [CoreParams(), CoreParams(num_fields=1, num_classes=1),
                                    CoreParams(patch_size=8, num_fields=1024, num_classes=256,
                                               bias_bits=40, max_width=4096,
                                               max_height=4096, max_quadrant=2048,
                                               coef_bits=18, request_depth=65536)])
def test_every_legal_extreme_has_a_map(params):
    rmap = RegisterMap(params)
    assert rmap.span <= 1 << 32
    assert render_markdown(params) and render_c_header(params)


def test_c_header_compiles_and_agrees(tmp_path):
    rmap = RegisterMap()
    checks = [("BRFCORE_CONTROL_OFFSET", rmap.offset("CONTROL")),
              ("BRFCORE_FRAME_SIZE_HEIGHT_MASK", rmap.mask("FRAME_SIZE", "HEIGHT")),
              ("BRFCORE_FRAME_SIZE_HEIGHT_SHIFT", 16),
              ("BRFCORE_ID_MAGIC_RESET", MAGIC),
              ("BRFCORE_CLASS_COEF_ROW_STRIDE", 4 * rmap.window("CLASS_COEF").dims[0].stride),
              ("BRFCORE_DICT_OFFSET", rmap.offset("DICT"))]
    prints = "".join(f'printf("%lu\\n", (unsigned long)({name}));\n' for name, _ in checks)
    (tmp_path / "t.c").write_text('#include <stdio.h>\n#include "brfcore_regs.h"\n'
                                  '#include "brfcore_regs.h"\n'      # the include guard
                                  f"int main(void) {{\n{prints}return 0;\n}}\n")
    subprocess.run(["cc", "-Wall", "-Werror", "-I", str(ROOT / "include"), "-o",
                    str(tmp_path / "t"), str(tmp_path / "t.c")], check=True)
    out = subprocess.run([str(tmp_path / "t")], check=True, capture_output=True, text=True)
    assert [int(x) for x in out.stdout.split()] == [value for _, value in checks]
