"""Careless inputs are refused before any work, with one line on stderr and
exit code 2 (or, for what is legal but suspect, a warning): the cases of
issue 21 that used to pass silently, give a traceback or hang."""

import argparse
import json

import numpy as np
import pytest
from PIL import Image

from brfcore import CoreParams
from brfcore.cli import main

from helpers import one_error_line


@pytest.mark.parametrize("argv, message", [
    (["bench", "model", "--repeat", "0", "--json"], "--repeat: 0 is out of range"),
    (["sim", "distance", "--backpressure", "-1"], "--backpressure: -1 is out of range"),
    (["sim", "extract", "--idle", "1.0"], "--idle: 1.0 is out of range: allowed 0 <= p < 1"),
    (["sim", "pool", "--window", "0"], "--window: 0 is out of range"),
    (["sim", "pool", "--step", "0"], "--step: 0 is out of range"),
    (["train-detector", "-o", "d.json", "--copies", "-1"], "--copies: -1 is out of range"),
    (["track", "frames", "--box", "1,1,8,8", "--max-frames", "0"], "--max-frames: 0"),
    (["track", "frames", "--box", "1,1,8,8", "--fps", "0"], "--fps: 0 is out of range"),
    (["run", "frames", "--max-frames", "0"], "--max-frames: 0 is out of range"),
    (["sim", "extract", "--size", "0x4"], "allowed a width and a height >= 1"),
])
def test_bad_numbers_are_one_line_errors(capsys, argv, message):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    one_error_line(capsys, message)


def test_the_library_refuses_them_too():
    from brfcore.flows.bench import bench_model
    from brfcore.model.pool import sliding_windows
    from brfcore.sim.engine import BenchConfig
    from brfcore.sim.cocotb_run import check_module_name
    for m in (float("inf"), float("-inf"), float("nan")):
        with pytest.raises(ValueError, match="sparsity"):          # not OverflowError
            CoreParams(sparsity=m)
    with pytest.raises(ValueError, match="repeat = 0"):           # not NaN in the JSON
        bench_model(argparse.Namespace(repeat=0))
    for name in ("idle", "backpressure"):
        for p in (1.0, -0.5):
            with pytest.raises(ValueError, match=f"{name} = {p}"):
                BenchConfig(inputs=[], outputs={}, **{name: p})
    for window, step in ((0, 8), (16, 0)):
        with pytest.raises(ValueError, match="out of range"):
            sliding_windows((64, 64), window, step)
    with pytest.raises(ValueError, match="Verilog identifier"):
        check_module_name("bad name!")
    assert check_module_name("brfcore_core$2") == "brfcore_core$2"


def test_train_detector_refuses_negative_counts():
    from brfcore.apps.detect.training import train_detector
    from brfcore.model import default_dictionary
    with pytest.raises(ValueError, match="copies = -1"):
        train_detector(default_dictionary(), CoreParams(num_classes=2), copies=-1)


def test_learn_refuses_more_patches_than_memory_takes(tmp_path, capsys):
    """It used to be a numpy _ArrayMemoryError traceback."""
    assert main(["learn", "-o", str(tmp_path / "d.json"), "--patches", "1000000000000"]) == 2
    one_error_line(capsys, "num_patches = 1000000000000 is out of range", "MAX_PATCHES")


def test_a_bad_module_name_is_refused_before_yosys(tmp_path, capsys):
    """It used to be a YosysError traceback."""
    assert main(["verilog", "distance", "-o", str(tmp_path / "x.v"), "--name", "bad name!"]) == 2
    one_error_line(capsys, "module name 'bad name!'")
    assert not (tmp_path / "x.v").exists()


@pytest.mark.parametrize("size", ["641x4", "700x520", "3x3"])
def test_sim_sizes_are_checked_against_the_build(capsys, monkeypatch, size):
    """641x4 used to time out after 85 s, 700x520 to run until killed."""
    from brfcore.flows import simulate

    def never(*args, **kwargs):
        raise AssertionError("simulated a frame the build cannot take")
    monkeypatch.setattr(simulate, "run_case", never)
    for block in ("extract", "pool"):
        assert main(["sim", block, "--size", size]) == 2
        one_error_line(capsys, f"size {size} is not a frame of this build", "640x512")


def test_extract_says_the_core_would_refuse_a_larger_image(tmp_path, capsys):
    Image.fromarray(np.full((900, 700), 100, np.uint8)).save(tmp_path / "big.png")
    assert main(["extract", str(tmp_path / "big.png"), "-o", str(tmp_path / "v.npy")]) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err and "the core would refuse it" in captured.err
    assert "700 x 900" in captured.err and "640 x 512" in captured.err
    assert np.load(tmp_path / "v.npy").shape[:2] == (900, 700)


def test_negative_numbers_in_a_box_are_parsed():
    from brfcore.cli import _negative_lists, parser
    argv = ["track", "clip", "--box", "-10,-10,40,40", "--box", "-1.5,2,3e1,4"]
    args = parser().parse_args(_negative_lists(argv))
    assert args.box == [[-10, -10, 40, 40], [-1.5, 2, 30, 4]]
    assert _negative_lists(["detect", "x", "--threshold", "-0.5"])[-1] == "-0.5"


# -- classifier and dictionary files --------------------------------------------------------

@pytest.fixture(scope="module")
def detector_doc():
    from brfcore.apps.detect.detector import default_detector
    return json.loads(default_detector().to_json())


@pytest.mark.parametrize("change, message", [
    (lambda c: c["coefs"][0].__setitem__(3, 0.7), "not a whole number: 0.7 at [0, 3]"),
    (lambda c: c["coefs"][1].__setitem__(0, float("nan")), "not a whole number: nan"),
    (lambda c: c["bias"].__setitem__(0, 1.5), "a bias is not a whole number"),
    (lambda c: c.__setitem__("classes", [0, 1, 2, 3, 4]), "5 class names for the class "
                                                          "matrix's 2 rows"),
    (lambda c: c["coefs"].__setitem__(0, [1, 2]), "coefs is not a regular array"),
])
def test_a_classifier_file_is_checked(tmp_path, capsys, detector_doc, change, message):
    """Fractions and NaN used to become 0 and INT64_MIN; extra names passed."""
    from brfcore.apps.detect.detector import Detector
    doc = json.loads(json.dumps(detector_doc))
    change(doc["classifier"])
    path = tmp_path / "det.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="corrupt detector file"):
        Detector.load(path)
    assert main(["detect", "coins", "--detector", str(path)]) == 2
    one_error_line(capsys, message)


def test_whole_floats_in_a_class_matrix_are_integers():
    from brfcore.model import QuantizedClassifier
    c = QuantizedClassifier(np.array([[1.0, -2.0]]), np.array([3.0]), np.arange(1))
    assert c.coefs.dtype == np.int64 and c.likelihoods([[1, 1]]).tolist() == [[2]]


def test_degenerate_dictionary_fields_are_warned_about(tmp_path, capsys):
    from brfcore.model import Dictionary, default_dictionary
    fields = default_dictionary().fields.copy()
    fields[[7, 9]] = 0                                   # all zeros, twice
    fields[20] = fields[3]                               # a copy
    path = tmp_path / "d.json"
    Dictionary(4, fields).save(path)
    assert main(["extract", "coins", "-o", str(tmp_path / "v.npy"),
                 "--dictionary", str(path)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("brfcore: warning:") for line in err), err
    assert "fields 7, 9 all zeros" in err[0]
    assert "2 duplicate fields (9 = 7, 20 = 3" in err[1]
    assert default_dictionary().degenerate() == []      # one all-ones field: the flat patch's
