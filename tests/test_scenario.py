"""Emulator scenarios: strict loading, the paper's uncertainty bounds, profiles, shipped files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from patrolbot.errors import ConfigError
from patrolbot.params import PhysicalParams
from patrolbot.paths import bundled_dir
from sim_server.scenario import Faults, Profile, Scenario, Uncertainty, check_scenario, load_scenario

SHIPPED = sorted(p.stem for p in (bundled_dir() / "sim").glob("*.yaml"))
PHYS = PhysicalParams()


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sc.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_required_scenarios_ship():
    for name in ("nominal", "case-b", "slip", "push", "latency", "low-battery", "estop"):
        assert name in SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_loads_and_says_what_it_models(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.source.endswith(f"{name}.yaml")
    text = (bundled_dir() / "sim" / f"{name}.yaml").read_text(encoding="utf-8")
    header = [ln for ln in text.splitlines()[:3] if ln.startswith("#")]
    assert len(header) >= 1 and len(header[0]) > 20
    if not name.startswith("fault-"):  # configs/sim/fault-*.yaml exist to inject faults
        assert sc.faults == Faults()  # link faults are off in every other shipped file


def test_case_b_matches_the_paper():
    sc = load_scenario("case-b")
    da_lo, da_hi, db_lo, db_hi = sc.uncertainty.delta_range(PHYS)
    assert da_lo == da_hi == pytest.approx(-0.014, abs=5e-4)
    assert db_lo == db_hi == pytest.approx(-0.071, abs=5e-4)


def test_shipped_disturbances():
    assert load_scenario("slip").slip.sigma == 0.01
    push = load_scenario("push").pushes
    assert [(p.at_s, p.duration_s, p.lateral_m_s) for p in push] == [(12.0, 0.5, 0.2)]
    lat = load_scenario("latency").latency
    assert (lat.delay_ms, lat.jitter_ms) == (30.0, 5.0)
    assert load_scenario("estop").estop.pressed_at_s is not None


@pytest.mark.parametrize(
    "text, key",
    [
        ("nmae: x\n", "'nmae'"),
        ("slip: {sigma: lots}\n", "slip.sigma"),
        ("slip: {sigma: -0.1}\n", "slip.sigma"),
        ("latency: {delay_ms: true}\n", "latency.delay_ms"),
        ("pushes: [{at_s: 1, wobble: 2}]\n", "'wobble'"),
        ("uncertainty: {delta_mass_kg: {kind: ramp}}\n", "uncertainty.delta_mass_kg.kind"),
        ("start_pose: [1, 2]\n", "start_pose"),
        ("faults: {packet_loss_pct: 150}\n", "faults.packet_loss_pct"),
        ("geometry: {track_pct: 50}\n", "geometry.track_pct"),
    ],
)
def test_bad_files_give_one_line_config_errors(tmp_path, text, key):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg and key in msg


def test_yaml_syntax_error_names_the_line(tmp_path):
    path = write(tmp_path, "slip:\n  sigma: [1,\n")
    with pytest.raises(ConfigError, match=r"line \d+"):
        load_scenario(path)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ConfigError, match="nominal") as info:
        load_scenario("no-such-scenario")
    assert "no-such-scenario" in str(info.value)


def test_the_loader_owns_the_source_key(tmp_path):
    with pytest.raises(ConfigError, match="source"):
        load_scenario(write(tmp_path, "source: x\n"))


def test_overrides_apply_and_are_validated():
    sc = load_scenario("slip", ["slip.sigma=0.02", "latency.delay_ms=10"])
    assert sc.slip.sigma == 0.02 and sc.latency.delay_ms == 10.0
    with pytest.raises(ConfigError, match="slip.sigma"):
        load_scenario("slip", ["slip.sigma=-1"])


@pytest.mark.parametrize(
    "text, what",
    [
        ("uncertainty: {delta_mass_kg: {value: 8}}\n", "alpha"),  # m = 54 kg: da = -0.036
        ("uncertainty: {delta_inertia_kgm2: {value: -0.3}}\n", "beta"),
        ("uncertainty: {delta_alpha: {kind: sine, amplitude: 0.04}}\n", "alpha"),
        ("uncertainty: {delta_beta: {kind: step, at_s: 5, step_to: 0.2}}\n", "beta"),
    ],
)
def test_uncertainty_outside_the_paper_bounds_is_refused(tmp_path, text, what):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=f"delta {what}.*allow_out_of_bounds"):
        load_scenario(path)
    relaxed = text.replace("uncertainty: {", "uncertainty: {allow_out_of_bounds: true, ")
    sc = load_scenario(write(tmp_path, relaxed))
    assert sc.uncertainty.allow_out_of_bounds


def test_corner_of_the_bounds_is_accepted():
    da_lo, da_hi, db_lo, db_hi = load_scenario("corners").uncertainty.delta_range(PHYS)
    assert 0.03 < da_hi <= 0.033 and 0.11 < db_hi <= 0.12


def test_non_physical_offsets_are_refused_even_when_allowed():
    sc = Scenario(uncertainty=Uncertainty(delta_mass_kg=Profile(value=-46.0), allow_out_of_bounds=True))
    with pytest.raises(ConfigError, match="non-positive"):
        check_scenario(sc, PHYS, "test")


def test_profiles():
    step = Profile(kind="step", value=1.0, at_s=2.0, step_to=3.0)
    assert (step.at(1.99), step.at(2.0), step.at(10.0)) == (1.0, 3.0, 3.0)
    assert step.extremes() == (1.0, 3.0) and step.varies
    sine = Profile(kind="sine", value=0.5, amplitude=2.0, period_s=4.0)
    assert sine.at(1.0) == pytest.approx(2.5) and sine.at(3.0) == pytest.approx(-1.5)
    assert sine.extremes() == (-1.5, 2.5)
    const = Profile(value=0.7)
    assert const.at(123.0) == 0.7 and not const.varies


def test_alpha_beta_follow_the_mass_profile():
    u = Uncertainty(delta_mass_kg=Profile(kind="sine", amplitude=3.0, period_s=8.0),
                    inertia_scales_with_mass=True)
    a, b = u.alpha_beta(PHYS, 2.0)  # sine peak: m = 49, I = 2.185 * 49/46
    assert a == pytest.approx(1 / (PHYS.wheel_radius_m * 49.0))
    assert b == pytest.approx(PHYS.half_track_m / (PHYS.wheel_radius_m * 2.185 * 49 / 46))
    a0, b0 = u.alpha_beta(PHYS, 0.0)
    assert (a0, b0) == (pytest.approx(PHYS.alpha), pytest.approx(PHYS.beta))
    assert math.isclose(u.delta_range(PHYS)[2], PHYS.half_track_m / (PHYS.wheel_radius_m * 2.185 * 49 / 46)
                        - PHYS.beta, rel_tol=1e-9)
