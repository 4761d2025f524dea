"""Latency-aware control on the ideal plant with a known delay (controller/predictor.py).

DelayedPlant (tests/plant_ideal.py) is the ideal unicycle whose commands act `delay` late; the
predictor must remove the oscillation that delay causes, and `auto` must find the delay itself.
"""

from __future__ import annotations

import pytest
from plant_ideal import DelayedPlant, run_predicted

from controller.laws import make_law
from controller.metrics import chattering_index, table2
from controller.predictor import Predictor, parse_predict
from controller.trajectory import load_trajectory


@pytest.fixture(scope="module")
def fig5():
    return load_trajectory("fig5")


def _metrics(rec):
    m = table2(rec["t"], rec["xe"], rec["ye"], rec["the"])
    m["ci_w"] = chattering_index(rec["w_cmd"], rec["wd"])
    return m


def test_a_quarter_second_delay_makes_the_plain_law_oscillate(fig5):
    m = _metrics(run_predicted(make_law("smc"), fig5, DelayedPlant(delay=0.25), Predictor("off")))
    assert m["ci_w"] > 10.0  # sustained oscillation of omega
    assert m["max_theta_e_deg"] > 5.0


@pytest.mark.parametrize("mode", [0.25, "auto"])
def test_the_predictor_removes_the_delay_induced_oscillation(fig5, mode):
    rec = run_predicted(make_law("smc"), fig5, DelayedPlant(delay=0.25), Predictor(mode))
    m = _metrics(rec)
    ideal = _metrics(run_predicted(make_law("smc"), fig5, DelayedPlant(delay=0.0), Predictor("off")))
    assert m["ci_w"] < 1.2 and m["ci_w"] < ideal["ci_w"] + 0.1
    assert m["max_theta_e_deg"] < 0.5 and m["max_ye_m"] < 0.002
    assert m["max_xe_m"] < (0.01 if mode != "auto" else 0.03)  # auto: before its estimate settles


@pytest.mark.parametrize("delay", [0.05, 0.15, 0.25])
def test_auto_estimates_the_delay(fig5, delay):
    rec = run_predicted(make_law("smc"), fig5, DelayedPlant(delay=delay), Predictor("auto"))
    assert rec["delay"][-1] == pytest.approx(delay, abs=0.015)


def test_no_delay_no_prediction(fig5):
    p = Predictor("auto")
    rec = run_predicted(make_law("smc"), fig5, DelayedPlant(delay=0.0), p)
    assert max(rec["delay"]) < 0.015
    assert p.describe()["mode"] == "auto"


def test_parse_predict():
    assert parse_predict("off") == "off" and parse_predict("AUTO") == "auto"
    assert parse_predict("120") == pytest.approx(0.12) and parse_predict("30ms") == pytest.approx(0.03)
    for bad in ("soon", "-5", "900", "nan"):
        with pytest.raises(ValueError):
            parse_predict(bad)
