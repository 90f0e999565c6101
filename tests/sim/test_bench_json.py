"""The bench's JSON between pytest and the cocotb simulator process: wide
payloads (a K = 400 core's results are 17,600+ bits) survive the round trip."""

import json

from brfcore.sim.engine import BenchConfig, BenchResult


def test_wide_payloads_round_trip():
    wide = (1 << 20_000) - 12345                     # 6,021 decimal digits
    config = BenchConfig(inputs=[("i", wide), ("i", 0, 3)], outputs={"o": 1})
    back = BenchConfig.from_json(json.loads(json.dumps(config.to_json())))
    assert back.inputs == [("i", wide), ("i", 0, 3)] and back.outputs == {"o": 1}
    result = BenchResult(input_cycles=[0, 4], outputs={"o": [wide, 7]},
                         output_cycles={"o": [9, 10]})
    again = BenchResult.from_json(json.loads(json.dumps(result.to_json())))
    assert again.outputs == {"o": [wide, 7]} and again.output_cycles == {"o": [9, 10]}
    assert again.input_cycles == [0, 4]
