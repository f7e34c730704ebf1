"""bench/codec.py runs as documented and prints the promised JSON (no timing asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_bench_codec_prints_json():
    out = subprocess.run(
        [sys.executable, str(REPO / "bench" / "codec.py"), "--iterations", "200"],
        check=True, capture_output=True, text=True, timeout=120,
    ).stdout
    result = json.loads(out)
    for case in ("joint_state", "constraint_estimate"):
        for part in ("encode_decode", "encode", "decode", "baseline_json_dumps_loads"):
            stats = result[case][part]
            assert 0 < stats["p50_us"] <= stats["p99_us"] <= stats["max_us"]
        assert result[case]["payload_bytes"] > 100
