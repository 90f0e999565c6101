import json


def test_demo_report(tmp_path):
    from brfcore.demo import run_demo
    assert run_demo(tmp_path) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["hardware"]["mismatches"] == 0
    assert report["extraction_hardware"]["mismatches"] == 0
    assert report["extraction_hardware"]["pixels"] == 40 * 24 + 20 * 12
    assert 0.2 < report["extraction"]["active_fraction"] < 0.4
    assert (tmp_path / "report.png").stat().st_size > 10_000
