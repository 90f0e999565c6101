import json


def test_demo_report(tmp_path):
    from brfcore.apps.demo import run_demo
    # the whole core on the model here: tests/test_core.py runs it on the simulators
    assert run_demo(tmp_path, core_simulator="model", core_frame=(48, 40), fpga=False) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["hardware"]["mismatches"] == 0
    assert report["extraction_hardware"]["mismatches"] == 0
    assert report["extraction_hardware"]["pixels"] == 40 * 24 + 20 * 12
    assert 0.2 < report["extraction"]["active_fraction"] < 0.4
    assert (tmp_path / "report.png").stat().st_size > 10_000
    core = report["core"]
    assert core["mismatches"] == 0
    assert core["requests"] == 5 * 3                  # 32 x 32 windows every 4 pixels
    assert (tmp_path / "detections.png").stat().st_size > 5_000
