"""Output files (brfcore.outputs): every command checks its outputs before
the work starts, and writes each file under a temporary name renamed into
place, so that a failed or interrupted run leaves the previous file intact."""

import numpy as np
import pytest

from brfcore.cli import main
from brfcore.outputs import Output, check_folder, check_output, replacing, write_text

from helpers import one_error_line


def test_a_failed_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("the good one\n")
    with pytest.raises(RuntimeError):
        with replacing(path) as f:
            f.write("half of the new")
            raise RuntimeError("killed")
    assert path.read_text() == "the good one\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]     # no temporary left
    write_text(path, "new\n")
    assert path.read_text() == "new\n" and len(list(tmp_path.iterdir())) == 1


def test_a_partial_output_is_kept_beside_the_name(tmp_path):
    path = tmp_path / "boxes.txt"
    path.write_text("old\n")
    out = Output(path, partial=tmp_path / "boxes.txt.partial")
    out.file.write("1,2,3,4\n")
    out.file.flush()
    assert (tmp_path / "boxes.txt.partial").read_text() == "1,2,3,4\n"    # visible as it goes
    assert out.keep_partial() == tmp_path / "boxes.txt.partial"
    assert path.read_text() == "old\n"


@pytest.mark.parametrize("bad, message", [("missing/x.npy", "no such folder"),
                                          ("afile/x.npy", "no such folder"),
                                          (".", "is a folder"),
                                          ("v.txt", "allowed a name ending in .npy")])
def test_check_output(tmp_path, bad, message):
    (tmp_path / "afile").write_text("")
    with pytest.raises((OSError, ValueError), match=message):
        check_output(tmp_path / bad, suffixes=(".npy",))
    assert check_output(tmp_path / "v.NPY", suffixes=(".npy",)) == tmp_path / "v.NPY"
    with pytest.raises(OSError, match="is a file"):
        check_folder(tmp_path / "afile")


def test_a_folder_that_takes_no_file_is_refused():
    """/proc refuses new files even to root (a permission test would not)."""
    with pytest.raises(OSError, match="cannot write there"):
        check_output("/proc/x.json")


def test_extract_interrupted_while_writing_keeps_the_old_volume(tmp_path, monkeypatch):
    out = tmp_path / "v.npy"
    np.save(out, np.arange(5))

    def killed(file, array, *a, **k):
        (file.write if hasattr(file, "write") else open(file, "wb").write)(b"\x93NUMPY half")
        raise KeyboardInterrupt
    monkeypatch.setattr(np, "save", killed)
    with pytest.raises(KeyboardInterrupt):
        main(["extract", "coins", "-o", str(out)])
    monkeypatch.undo()
    assert np.load(out).tolist() == [0, 1, 2, 3, 4]
    assert [p.name for p in tmp_path.iterdir()] == ["v.npy"]


@pytest.mark.parametrize("argv, name", [
    (["extract", "coins", "-o", "{d}/name"], "allowed a name ending in .npy"),
    (["extract", "coins", "-o", "{d}"], "is a folder"),
    (["detect", "coins", "--out", "{d}/noext"], "allowed a name ending in .png"),
])
def test_output_names_are_refused_not_changed(tmp_path, capsys, argv, name):
    """`-o name` used to print `wrote name` and write name.npy."""
    assert main([a.format(d=tmp_path) for a in argv]) == 2
    one_error_line(capsys, name)
    assert list(tmp_path.iterdir()) == []


def _work_must_not_start(*args, **kwargs):
    raise AssertionError("the work started before the output was checked")


@pytest.mark.parametrize("argv, work", [
    (["learn", "-o", "{bad}/d.json", "--patches", "1000"], "brfcore.model.learn_dictionary"),
    (["extract", "coins", "-o", "{bad}/v.npy"], "brfcore.model.extract_pfv"),
    (["verilog", "distance", "-o", "{bad}/x.v"], "brfcore.sim.cocotb_run.emit_verilog"),
    (["verilog", "core", "-o", "{bad}/x.v"], "brfcore.hdl.core.Core"),
    (["registers", "markdown", "-o", "{bad}/r.md"], "brfcore.registers.render_markdown"),
    (["detect", "coins", "--out", "{bad}/d.png"], "brfcore.apps.detect.detector.detect"),
    (["train-detector", "-o", "{bad}/det.json"],
     "brfcore.apps.detect.training.train_detector"),
    (["timing", "all", "--report", "{file}"], "brfcore.flows.timing.timing_report"),
    (["resources", "core", "--report", "{file}"], "brfcore.flows.resources.resources_core"),
    (["quartus", "-o", "{file}"], "brfcore.flows.quartus.write_core_project"),
    (["bench", "detect", "--data", "{d}", "--sequences", "s", "--plot", "{file}/pr.png"],
     "brfcore.apps.detect.bench.load_sequence"),
    (["sim", "distance", "--waves", "{bad}/w.vcd"], "brfcore.flows.simulate.run_case"),
    (["demo", "--out", "{file}"], "brfcore.apps.demo.demo.default_dictionary"),
])
def test_outputs_are_checked_before_the_work(tmp_path, capsys, monkeypatch, argv, work):
    (tmp_path / "afile").write_text("")
    (tmp_path / "s" / "imgs").mkdir(parents=True)             # a sequence for bench detect
    (tmp_path / "s" / "s_frames.txt").write_text("1,1\n")
    (tmp_path / "s" / "s_gt.txt").write_text("1,1,8,8\n")
    monkeypatch.setattr(work, _work_must_not_start)
    argv = [a.format(bad=tmp_path / "no", file=tmp_path / "afile", d=tmp_path) for a in argv]
    assert main(argv) == 2
    one_error_line(capsys, "brfcore: error:", str(tmp_path))
