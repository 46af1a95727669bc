"""The benchmarks of #27 run and report what they claim (their numbers are figures, not
asserted: they differ 2-4x between machines)."""

from __future__ import annotations

import builtins

import pytest

from tools import bench_basilisk, bench_tick


def test_the_tick_benchmark_times_the_tick_without_the_bus_and_names_its_parts(capsys):
    out = bench_tick.measure(60)
    assert out["all"]["ticks"] > 40
    assert set(out["by_mode"]) == {"FS", "DT", "PS"}
    assert out["by_mode"]["PS"]["ticks"] > 0  # the reference writes were timed too
    parts = out["median_ms_of_the_parts"]
    assert 0 < parts["ads"] < out["all"]["max_ms"]
    # two checked housekeeping reads of 31 bytes, a mode or reference write: > 64 bytes
    assert out["i2c_bytes_per_tick_max"] > 64


def test_the_basilisk_benchmark_flies_the_shared_scenario():
    pytest.importorskip("Basilisk", reason="the 'basilisk' extra")
    out = bench_basilisk.run_basilisk(30.0, 0.1)
    assert out["run_s"] > 0 and out["final_rate_deg_s"] > 0


def test_the_basilisk_benchmark_is_skipped_in_words_without_bsk(monkeypatch, capsys):
    real_import = builtins.__import__

    def no_basilisk(name, *args, **kwargs):
        if name == "Basilisk" or name.startswith("Basilisk."):
            raise ImportError("No module named 'Basilisk'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_basilisk)
    assert bench_basilisk.main(["--duration", "10", "--repeat", "1"]) == 0
    captured = capsys.readouterr()
    assert "skipped: bsk is not installed" in captured.err and not captured.out
