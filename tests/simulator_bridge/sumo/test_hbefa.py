"""HBEFA fuel through SUMO's emissionsDrivingCycle (simulator_bridge.sumo.hbefa): the tool's fuel
integrates like a rate (closed-form cycles), ids survive, bad input is refused by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simulator_bridge.sumo.hbefa import hbefa_fuel_g, hbefa_idle_gps, read_fuel_g, write_amitran


def _cruise(vid: int, v: float, t_end: float, dt: float = 0.1) -> tuple[np.ndarray, ...]:
    t = np.round(np.arange(0.0, t_end, dt), 6)
    return t, np.full(t.size, vid), np.full(t.size, v), np.zeros(t.size)


def _cat(*parts: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    return tuple(np.concatenate(cols) for cols in zip(*parts, strict=True))


def test_cruise_fuel_is_rate_times_time_and_keeps_ids() -> None:
    # Two vehicles at the same speed, one twice as long: twice the fuel; a third idles.
    t, ids, v, a = _cat(_cruise(3, 12.0, 100.0), _cruise(7, 12.0, 50.0), _cruise(9, 0.0, 40.0))
    fuel = hbefa_fuel_g(t, ids, v, a, 0.1)
    assert set(fuel) == {3, 7, 9}
    assert fuel[3] == pytest.approx(2.0 * fuel[7], rel=1e-6)
    assert fuel[9] == pytest.approx(40.0 * hbefa_idle_gps(), rel=1e-6)
    assert fuel[3] / 100.0 > hbefa_idle_gps() > 0.0  # cruising burns more than idling


def test_one_hertz_cycle_matches_the_full_rate_on_a_smooth_cycle() -> None:
    dt = 0.1
    t = np.round(np.arange(0.0, 60.0, dt), 6)
    v = 8.0 + 4.0 * np.sin(2 * np.pi * t / 30.0)
    a = 4.0 * 2 * np.pi / 30.0 * np.cos(2 * np.pi * t / 30.0)
    ids = np.zeros(t.size, dtype=np.int64)
    full = hbefa_fuel_g(t, ids, v, a, dt, cycle_s=dt)[0]
    one_hz = hbefa_fuel_g(t, ids, v, a, dt)[0]
    assert one_hz == pytest.approx(full, rel=0.02)


def test_non_finite_samples_are_left_out() -> None:
    t, ids, v, a = _cruise(1, 10.0, 20.0)
    v_gone = np.where(t >= 10.0, np.nan, v)  # the vehicle left the network at 10 s
    half = hbefa_fuel_g(t, ids, v_gone, a, 0.1)[1]
    assert half == pytest.approx(hbefa_fuel_g(*_cruise(1, 10.0, 10.0), 0.1)[1], rel=1e-9)
    assert hbefa_fuel_g(t, ids, np.full(t.size, np.nan), a, 0.1) == {}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cycle_s": 0.25}, "cycle_s must be a positive multiple of dt_s=0.1, got 0.25"),
        ({"cycle_s": -1.0}, "cycle_s"),
        ({"dt_s": 0.0}, "dt_s must be finite and > 0, got 0.0"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, float], match: str) -> None:
    t, ids, v, a = _cruise(1, 10.0, 5.0)
    args = {"dt_s": 0.1, **kwargs}
    with pytest.raises(ValueError, match=match):
        hbefa_fuel_g(t, ids, v, a, args.pop("dt_s"), **args)


def test_shapes_must_agree() -> None:
    with pytest.raises(ValueError, match="flat arrays of one length"):
        hbefa_fuel_g([0.0, 0.1], [1], [1.0, 1.0], [0.0, 0.0], 0.1)


def test_amitran_file_units_and_emission_output_reader(tmp_path: Path) -> None:
    src = tmp_path / "t.xml"
    n = write_amitran(src, np.array([0.1, 0.0]), np.array([5, 5]), np.array([1.234, -0.5]),
                      np.array([0.5, -1.0]), 0.1)
    text = src.read_text()
    assert n == 2 and 'timeStepSize="100"' in text
    # sorted by time; cm/s, mm/s^2, ms; a negative speed is clipped to 0
    assert text.index('time="0"') < text.index('time="100"')
    assert 'speed="0" acceleration="-1000" time="0"' in text
    assert 'speed="123" acceleration="500" time="100"' in text
    out = tmp_path / "e.xml"
    out.write_text(
        '<emission-export><timestep time="0.00"><vehicle id="5" fuel="1000"/>'
        '<vehicle id="6" fuel="500"/></timestep><timestep time="1.00">'
        '<vehicle id="5" fuel="3000"/></timestep></emission-export>'
    )
    assert read_fuel_g(out, 1.0) == {5: pytest.approx(4.0), 6: pytest.approx(0.5)}
