"""docs/configuration.md is what the code says: regenerate it with
``python -m tools.config_reference`` when a setting, its range or its comment changes."""

from __future__ import annotations

from tools import config_reference


def test_the_configuration_reference_is_up_to_date():
    assert config_reference.OUT.read_text() == config_reference.text(), (
        "docs/configuration.md is out of date: python -m tools.config_reference"
    )


def test_every_setting_is_in_the_reference_with_a_range_taken_from_the_validator():
    from flightsw import config as cfg

    keys = {row[0]: row for row in config_reference.rows()}
    for section, names in cfg.to_dict(cfg.AdcsConfig()).items():
        for name in names:
            assert f"{section}.{name}" in keys
    assert keys["ads.igrf_degree"][3] == "an integer 1-13"
    # the keys unset by default are there too, with what they take
    assert keys["ads.inertia_kg_m2"][3] == "6 numbers" and keys["ads.inertia_kg_m2"][4] == "none"
    assert keys["ads.eclipse_torque_nm"][3] == "a number in [0.0, 1e-05] or none"
    assert keys["ads.thermistor_offset_c"][2] == "°C"
    assert keys["modes.detumbled_hold_s"][3] == "a number in [1.0, 86400.0]"
    assert all(row[5] for row in keys.values()), [k for k, r in keys.items() if not r[5]]
