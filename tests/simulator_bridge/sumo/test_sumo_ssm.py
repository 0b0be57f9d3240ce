"""Reading SUMO's SSM device output (simulator_bridge.sumo.ssm), on handmade files."""

from __future__ import annotations

from pathlib import Path

import pytest

from simulator_bridge.sumo.ssm import read_ssm, ssm_options


def _conflict(ttc: str, pet: str) -> str:
    return (
        f'<conflict begin="1" end="2" ego="a" foe="b"><minTTC time="1" value="{ttc}"/>'
        f'<PET time="2" value="{pet}"/></conflict>'
    )


def test_minimum_quantile_and_serious_count(tmp_path: Path) -> None:
    path = tmp_path / "ssm.xml"
    body = "".join(_conflict(t, p) for t, p in (("2.5", "0.4"), ("NA", "1.5"), ("1.2", "NA")))
    path.write_text(f"<SSMLog>{body}</SSMLog>")
    got = read_ssm(path)
    assert got["conflicts_logged"] == 3
    assert got["ttc_s_min"] == 1.2 and got["pet_s_min"] == 0.4
    assert got["pet_s_p01"] == pytest.approx(0.4 + 0.01 * 1.1, abs=1e-3)  # linear quantile
    assert got["pet_below_1s"] == 1


def test_empty_and_missing_files(tmp_path: Path) -> None:
    empty = tmp_path / "e.xml"
    empty.write_text("<SSMLog></SSMLog>")
    got = read_ssm(empty)
    assert got["conflicts_logged"] == 0 and got["pet_s_min"] is None
    assert read_ssm(tmp_path / "none.xml") == {"missing": str(tmp_path / "none.xml")}


def test_options_equip_every_vehicle(tmp_path: Path) -> None:
    opts = ssm_options(tmp_path / "s.xml")
    assert opts[opts.index("--device.ssm.probability") + 1] == "1"
    assert opts[opts.index("--device.ssm.file") + 1] == str(tmp_path / "s.xml")
