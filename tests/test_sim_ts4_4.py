"""TS4.4 through the whole chain: ``adcs sim ts4.4 --json PATH`` (one orbit, both attitudes)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


@pytest.mark.slow  # a long simulation (20-55 s): pytest -m slow
def test_ts4_4_model_correction_is_below_3_degrees_rms_in_both_attitudes(tmp_path):
    out = tmp_path / "ts44.json"
    result = subprocess.run(
        [sys.executable, "-m", "tools.cli", "sim", "ts4.4", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    errors = data["sun_vector_error_deg"]
    print(
        f"\nTS4.4 sun-vector RMS error (°): {json.dumps(errors)}; "
        f"5° attitude error: {data['extras']['model_attitude_error_5deg']}"
    )
    assert set(errors) == {"cam", "ps"}
    for attitude in ("cam", "ps"):
        e = errors[attitude]
        assert set(e) == {"none", "report", "model"}
        assert data["samples"][attitude] > 2000  # the sunlit part of one orbit, every second
        assert e["model"] < 3.0  # the goal; the report reached 8.9° (CAM) and 9.3° (PS)
        assert e["model"] < e["none"] and e["model"] < e["report"]
        assert data["extras"]["model_attitude_error_5deg"][attitude] < 3.0
    assert data["wall_s"] > 0 and data["duration_s"] > 5000
