"""`make demo` (apps.demo.run_demo) with the whole core on the model: the
blocks match the model, the core's top detection is her face, the vision
system starts a track on the moving face, the pictures are written."""

import json

import numpy as np

# the astronaut's face (rows, columns inclusive), as scikit-image's LBP cascade finds it
ASTRONAUT_FACE = [71, 177, 155, 261]


def _iou(a, b):
    inter = np.prod([max(0, min(a[i + 2], b[i + 2]) - max(a[i], b[i]) + 1) for i in (0, 1)])
    areas = [(r1 - r0 + 1) * (c1 - c0 + 1) for r0, c0, r1, c1 in (a, b)]
    return inter / (sum(areas) - inter)


def test_demo_report(tmp_path):
    from brfcore.apps.demo import run_demo
    # the whole core on the model here: tests/test_core.py runs it on the simulators
    assert run_demo(tmp_path, core_simulator="model", fpga=False) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["hardware"]["mismatches"] == 0
    assert report["extraction_hardware"]["mismatches"] == 0
    assert report["extraction_hardware"]["pixels"] == 40 * 24 + 20 * 12
    assert 0.2 < report["extraction"]["active_fraction"] < 0.4
    assert (tmp_path / "report.png").stat().st_size > 10_000
    core = report["core"]
    assert core["mismatches"] == 0
    assert core["frames"] == ["96x96", "80x80", "64x64", "48x48"]    # four scales of 80 x 80
    assert core["requests"] == 81 + 49 + 25 + 9                       # 32 x 32 every 8 pixels
    # the best window is her face: boxes in the astronaut picture's pixels
    top = core["detections"][0]
    assert _iou(top["box"], ASTRONAUT_FACE) >= 0.5, core["detections"]
    assert core["top_iou"] == round(_iou(top["box"], ASTRONAUT_FACE), 3)
    assert (tmp_path / "detections.png").stat().st_size > 20_000
    # the system: detections start a track that is on her face in the last frame
    system = report["system"]
    assert system["frames"] == 7 and system["tracks_started"]
    x, y, w, h = system["face"]
    (track,) = [t for t in system["last_frame"]["tracks"] if not t["lost"]]
    tx, ty, tw, th = track["box"]
    assert x <= tx + tw / 2 <= x + w and y <= ty + th / 2 <= y + h, system["last_frame"]
    assert sum(system["moving_regions"]) > 0 and system["moving_faces"][1] >= 1
    assert (tmp_path / "system.png").stat().st_size > 10_000
