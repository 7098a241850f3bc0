"""Tests of :mod:`pamsim.scenarios`: strict loading, round trips, table references, runs.

Default values of the parameter models (gains, valve, friction, ...) are being tuned
elsewhere, so nothing here hard-codes them: expected numbers are read from the
models (``model_fields``, properties such as ``slack_contraction``), and the values a
test sets are its own inputs.
"""
from __future__ import annotations

import math
import shutil
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from pydantic import BaseModel

from pamsim.controllers.pid import PIDParams
from pamsim.params import (
    BAR,
    JointParams,
    KneeParams,
    MuscleParams,
    PneumaticParams,
    SimulationParams,
    StartParams,
)
from pamsim.plants.knee import pack
from pamsim.references import (
    GaitReference,
    SineReference,
    SquareReference,
    TableReference,
    TriangleReference,
)
from pamsim.scenarios import (
    ConfigError,
    Scenario,
    dump_scenario,
    load_scenario,
    parameter_rows,
    parse_scenario,
)

EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "examples"
EXAMPLES = sorted(EXAMPLES_DIR.glob("*.toml"))


def problems_of(text: str, **kwargs) -> list[str]:
    """The problems of an invalid scenario text (fails the test if it is valid)."""
    with pytest.raises(ConfigError) as info:
        parse_scenario(text, **kwargs)
    assert info.value.problems, "a ConfigError must list at least one problem"
    assert str(info.value).startswith("invalid scenario ")
    return info.value.problems


def the_problem(text: str, **kwargs) -> str:
    problems = problems_of(text, **kwargs)
    assert len(problems) == 1, problems
    return problems[0]


def write_csv(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def bounds_text(model: type[BaseModel], name: str) -> str:
    """The allowed range of a field as the message should show it, e.g. ``(0.0, 100.0]``."""
    low = high = None
    for item in model.model_fields[name].metadata:
        if getattr(item, "gt", None) is not None:
            low = f"({item.gt}"
        if getattr(item, "ge", None) is not None:
            low = f"[{item.ge}"
        if getattr(item, "lt", None) is not None:
            high = f"{item.lt})"
        if getattr(item, "le", None) is not None:
            high = f"{item.le}]"
    assert low and high, f"{model.__name__}.{name} should have both bounds for this test"
    return f"{low}, {high}"


def unit_of(model: type[BaseModel], name: str) -> str:
    return model.model_fields[name].json_schema_extra["unit"]


# --------------------------------------------------------------------------- examples


@pytest.mark.parametrize("path", EXAMPLES or [None], ids=lambda p: p.name if p else "none")
def test_every_example_loads(path):
    if path is None:
        pytest.skip(f"no example scenarios in {EXAMPLES_DIR} yet")
    import tomllib

    from pamsim.scenarios.plant import (
        dump_plant_scenario,
        is_plant_scenario,
        load_plant_scenario,
        parse_plant_scenario,
    )

    if is_plant_scenario(tomllib.loads(path.read_text(encoding="utf-8"))):  # the leg's
        scenario = load_plant_scenario(path)
        assert parse_plant_scenario(dump_plant_scenario(scenario)) == scenario
        return
    scenario = load_scenario(path)
    assert isinstance(scenario, Scenario)
    # an example states valid TOML that also survives a dump / parse cycle
    again = parse_scenario(dump_scenario(scenario))
    np.testing.assert_array_equal(pack(again.plant), pack(scenario.plant))


# --------------------------------------------------------------------------- round trip


def _references(tmp_path: Path) -> dict:
    table = write_csv(tmp_path / "table.csv",
                      "time_s,angle_deg\n0.0,0.0\n0.25,12.5\n0.5,-7.25\n1.0,3.0\n")
    mot = tmp_path / "copy_of_gait.mot"
    with resources.as_file(resources.files("pamsim").joinpath("data/normal_gait.mot")) as src:
        shutil.copyfile(src, mot)
    return {
        "square": SquareReference(low_deg=-20.0, high_deg=25.0, period_s=1.5),
        "triangle": TriangleReference(low_deg=5.0, high_deg=35.0, period_s=3.0),
        "sine": SineReference(low_deg=-12.5, high_deg=40.0, period_s=2.5),
        "gait": GaitReference(stride_s=1.3),
        "gait-file": GaitReference(stride_s=0.9, file=str(mot)),
        "table": TableReference(file=str(table), interpolation="linear", repeat=True),
    }


ROUND_TRIP_STARTS = {
    "resolved-start": StartParams(),
    "explicit-start": StartParams(angle_deg=7.5, mean_gauge_pressure_bar=2.25),
}


@pytest.mark.parametrize("start", ROUND_TRIP_STARTS, ids=str)
@pytest.mark.parametrize("kind", ["square", "triangle", "sine", "gait", "gait-file", "table"])
def test_dump_then_parse_round_trips(tmp_path, kind, start):
    reference = _references(tmp_path)[kind]
    plant = KneeParams(muscle=MuscleParams(radius_mm=9.5, coulomb_friction_N=7.0),
                       joint=JointParams(shank_mass_kg=1.25, shank_length_m=0.42),
                       pneumatics=PneumaticParams(supply_pressure_bar_abs=6.5))
    scenario = Scenario(
        name=f"round-trip {kind}", description='quotes " and back\\slash and unicode: \u00b0',
        plant=plant, controller=PIDParams(kp_per_rad=2.5, ki_per_rad_s=1.5, sample_rate_hz=500.0),
        reference=reference,
        simulation=SimulationParams(duration_s=3.0, time_step_s=5e-4, method="heun"),
        start=ROUND_TRIP_STARTS[start])

    text = dump_scenario(scenario)
    tomllib.loads(text)  # valid TOML on its own
    back = parse_scenario(text)

    # Derived values stay derived (written as comments): the reload is the same scenario.
    expected, got = scenario.model_dump(), back.model_dump()
    assert got == expected
    np.testing.assert_array_equal(pack(back.plant), pack(scenario.plant))
    assert type(back.reference) is type(scenario.reference)
    t = np.linspace(0.0, 3.0, 301)
    np.testing.assert_array_equal(back.reference.sample(t), scenario.reference.sample(t))
    # A dumped scenario is a fixed point of dump(parse(.)).
    assert dump_scenario(back) == text


def test_dump_escapes_newlines_in_strings():
    scenario = Scenario(description="first line\nsecond line\ttabbed")
    assert parse_scenario(dump_scenario(scenario)).description == scenario.description


def test_dump_of_defaults_parses_to_defaults():
    back = parse_scenario(dump_scenario(Scenario()))
    np.testing.assert_array_equal(pack(back.plant), pack(Scenario().plant))
    assert back.controller == Scenario().controller
    assert back.simulation == Scenario().simulation
    assert back.reference == Scenario().reference


# --------------------------------------------------------------------------- strict loading


def test_empty_text_gives_the_defaults():
    assert parse_scenario("") == Scenario()


def test_unknown_key_at_top_level():
    problem = the_problem('bogus_key = 1\nname = "x"\n')
    assert problem.startswith("bogus_key:")
    assert "unknown key" in problem
    for name in Scenario.model_fields:
        assert name in problem


@pytest.mark.parametrize("section, model", [
    ("plant.muscle", MuscleParams), ("plant.joint", JointParams),
    ("plant.pneumatics", PneumaticParams), ("controller", PIDParams),
    ("simulation", SimulationParams), ("start", StartParams), ("plant", KneeParams),
])
def test_unknown_key_in_a_nested_section(section, model):
    problem = the_problem(f"[{section}]\nradius_typo = 1.0\n")
    assert problem.startswith(f"{section}.radius_typo:"), problem
    assert "unknown key" in problem
    allowed = problem.split("allowed keys here:", 1)[1]
    assert [k.strip() for k in allowed.split(",")] == list(model.model_fields)


def test_unknown_key_in_a_reference_names_the_reference_fields():
    problem = the_problem('[reference]\nkind = "square"\namplitude = 3\n')
    assert problem.startswith("reference.amplitude:"), problem  # no ".square." in the path
    for name in SquareReference.model_fields:
        assert name in problem


@pytest.mark.parametrize("section, model, field, value", [
    ("plant.muscle", MuscleParams, "radius_mm", -1),
    ("plant.muscle", MuscleParams, "braid_angle_deg", 60.0),
    ("plant.joint", JointParams, "pulley_radius_mm", 0.0),
    ("controller", PIDParams, "sample_rate_hz", 0),
    ("simulation", SimulationParams, "duration_s", -2.0),
    ("simulation", SimulationParams, "time_step_s", 1.0),
    ("start", StartParams, "angle_deg", 120.0),
])
def test_out_of_range_value_names_field_unit_and_range(section, model, field, value):
    problem = the_problem(f"[{section}]\n{field} = {value!r}\n")
    assert problem.startswith(f"{section}.{field} = {value!r}"), problem
    assert "out of range" in problem
    assert f"{bounds_text(model, field)} {unit_of(model, field)}" in problem
    assert model.model_fields[field].description in problem


def test_out_of_range_radius_message_spelled_out():
    problem = the_problem("[plant.muscle]\nradius_mm = -1\n")
    assert "plant.muscle.radius_mm" in problem
    assert "[0.5, 100.0] mm" in problem  # the documented bound of a muscle radius


@pytest.mark.parametrize("kind, model", [("square", SquareReference),
                                         ("triangle", TriangleReference),
                                         ("sine", SineReference)])
def test_out_of_range_period(kind, model):
    problem = the_problem(f'[reference]\nkind = "{kind}"\nperiod_s = 0\n')
    assert problem.startswith("reference.period_s = 0"), problem
    assert f"{bounds_text(model, 'period_s')} s" in problem


def test_out_of_range_gait_stride():
    problem = the_problem('[reference]\nkind = "gait"\nstride_s = 0.0\n')
    assert problem.startswith("reference.stride_s = 0.0"), problem
    assert f"{bounds_text(GaitReference, 'stride_s')} s" in problem


def test_non_finite_values_are_rejected():
    for text in ("[plant.muscle]\nradius_mm = nan\n", "[simulation]\nduration_s = inf\n",
                 "[plant.joint]\ninertia_kgm2 = nan\n"):
        problem = the_problem(text)
        assert "out of range" in problem


@pytest.mark.parametrize("text, field, unit", [
    ('[controller]\nkp_per_rad = "fast"\n', "controller.kp_per_rad", "1/rad"),
    ('[plant.muscle]\nradius_mm = [1, 2]\n', "plant.muscle.radius_mm", "mm"),
    ('[start]\nangle_deg = "up"\n', "start.angle_deg", "deg"),
    ('[simulation]\nmethod = "leapfrog"\n', "simulation.method", None),
    ('[reference]\nkind = "table"\nfile = "x.csv"\ninterpolation = "cubic"\n',
     "reference.interpolation", None),
])
def test_wrong_type(text, field, unit):
    problem = the_problem(text)
    assert problem.startswith(field), problem
    if unit is not None:
        assert f"unit {unit}" in problem


def test_wrong_type_for_a_section():
    problem = the_problem("plant = 3\n")
    assert problem.startswith("plant = 3"), problem
    problem = the_problem("[plant]\nmuscle = 3\n")
    assert problem.startswith("plant.muscle = 3"), problem


def test_wrong_method_lists_the_tableaus():
    from pamsim.engine.tableau import TABLEAUS

    problem = the_problem('[simulation]\nmethod = "leapfrog"\n')
    for name in TABLEAUS:
        assert repr(name) in problem


@pytest.mark.parametrize("text", ["[simulation]\nduration_s = true\n",
                                  '[controller]\nkp_per_rad = "4"\n'])
def test_wrong_type_is_not_coerced(text):
    problems_of(text)


@pytest.mark.parametrize("text", ['[reference]\nkind = "spiral"\n',
                                  "[reference]\nperiod_s = 1.0\n",  # no kind at all
                                  "[reference]\nkind = 3\n"])
def test_unknown_or_missing_reference_kind(text):
    problem = the_problem(text)
    assert problem.startswith("reference"), problem
    assert "kind" in problem
    for kind in ("square", "triangle", "sine", "gait", "table"):
        assert kind in problem


def test_reference_must_be_a_table():
    problem = the_problem('reference = "sine"\n')
    assert problem.startswith("reference"), problem


def test_reference_low_must_be_below_high():
    problem = the_problem('[reference]\nkind = "sine"\nlow_deg = 10.0\nhigh_deg = 5.0\n')
    assert problem.startswith("reference:"), problem
    assert "high_deg" in problem and "low_deg" in problem


def test_invalid_toml_syntax():
    problem = the_problem('name = "x"\n[plant.muscle\nradius_mm = 1\n', source="bad.toml")
    assert "not valid TOML" in problem
    assert "line 2" in problem
    with pytest.raises(ConfigError, match="bad.toml"):
        parse_scenario("x = = 1", source="bad.toml")


def test_missing_file(tmp_path):
    path = tmp_path / "does-not-exist.toml"
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(path) in str(info.value)
    assert "cannot read" in info.value.problems[0]


def test_folder_instead_of_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_scenario(tmp_path)


def test_schema_version_from_the_future():
    problem = the_problem("schema_version = 99\n")
    assert problem.startswith("schema_version = 99")


def test_several_errors_are_all_reported():
    text = ("unknown_top = 1\n"
            "[plant.muscle]\nradius_mm = -1\n"
            "[controller]\nsample_rate_hz = 0\nbogus = 3\n"
            "[simulation]\nduration_s = -1.0\n")
    problems = problems_of(text)
    assert len(problems) == 5, problems
    message = str(ConfigError("<string>", problems))
    for path in ("unknown_top", "plant.muscle.radius_mm", "controller.sample_rate_hz",
                 "controller.bogus", "simulation.duration_s"):
        assert sum(p.startswith(path) for p in problems) == 1, (path, problems)
        assert path in message


def test_initial_contraction_above_slack_contraction():
    eps_max = MuscleParams().slack_contraction
    too_much = eps_max + 0.5 * (1.0 - eps_max)  # valid on its own (< 1), beyond slack
    problem = the_problem(f"[plant.joint]\ninitial_contraction = {too_much!r}\n")
    assert problem.startswith("plant:"), problem
    assert "joint.initial_contraction" in problem
    assert f"{eps_max:.4f}" in problem
    assert repr(too_much) in problem


def test_initial_contraction_checked_against_the_muscle_it_is_paired_with():
    # A contraction that the default muscle accepts, but a muscle with a wider braid does not.
    wide = MuscleParams(braid_angle_deg=40.0)
    assert wide.slack_contraction < MuscleParams().slack_contraction
    eps0 = 0.5 * (wide.slack_contraction + MuscleParams().slack_contraction)
    parse_scenario(f"[plant.joint]\ninitial_contraction = {eps0!r}\n")
    problem = the_problem(f"[plant.muscle]\nbraid_angle_deg = 40.0\n"
                          f"[plant.joint]\ninitial_contraction = {eps0!r}\n")
    assert "joint.initial_contraction" in problem
    assert f"{wide.slack_contraction:.4f}" in problem
    # just below the slack contraction is accepted
    below = float(np.nextafter(wide.slack_contraction, 0.0))
    parse_scenario(f"[plant.muscle]\nbraid_angle_deg = 40.0\n"
                   f"[plant.joint]\ninitial_contraction = {below!r}\n")


@pytest.mark.parametrize("supply, atmosphere", [(1.1, 1.2), (1.1, 1.1)])
def test_supply_pressure_must_exceed_atmospheric(supply, atmosphere):
    problem = the_problem(f"[plant.pneumatics]\nsupply_pressure_bar_abs = {supply}\n"
                          f"atmospheric_pressure_bar_abs = {atmosphere}\n")
    assert problem.startswith("plant.pneumatics:"), problem
    assert "supply_pressure_bar_abs" in problem and "atmospheric_pressure_bar_abs" in problem
    assert f"{supply} bar" in problem and f"{atmosphere} bar" in problem


def test_supply_pressure_at_or_below_one_bar_is_out_of_range():
    problem = the_problem("[plant.pneumatics]\nsupply_pressure_bar_abs = 1.0\n")
    assert problem.startswith("plant.pneumatics.supply_pressure_bar_abs = 1.0"), problem
    assert "bar (absolute)" in problem


# --------------------------------------------------------------------------- table references


def test_table_file_resolved_against_the_scenario_folder(tmp_path, monkeypatch):
    folder = tmp_path / "scenarios"
    write_csv(folder / "data" / "steps.csv", "time_s,angle_deg\n0,0\n0.1,10\n0.2,5\n")
    path = folder / "knee.toml"
    path.write_text('[reference]\nkind = "table"\nfile = "data/steps.csv"\n', encoding="utf-8")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # a path relative to the working folder would not exist

    scenario = load_scenario(path)
    assert Path(scenario.reference.file) == folder / "data" / "steps.csv"
    times, angles = scenario.reference.table()
    np.testing.assert_array_equal(times, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(angles, [0.0, 10.0, 5.0])
    # hold: each value until the next row, then the last one (no repeat)
    np.testing.assert_allclose(scenario.reference.sample(np.array([0.0, 0.05, 0.1, 0.15, 0.2, 9])),
                               np.radians([0.0, 0.0, 10.0, 10.0, 5.0, 5.0]))

    # the same relative path through load_scenario with a relative scenario path
    monkeypatch.chdir(tmp_path)
    scenario = load_scenario(Path("scenarios") / "knee.toml")
    assert Path(scenario.reference.file).resolve() == folder / "data" / "steps.csv"


def test_table_absolute_file_is_kept(tmp_path):
    table = write_csv(tmp_path / "abs.csv", "time_s,angle_deg\n0,1\n1,2\n")
    scenario = parse_scenario(f'[reference]\nkind = "table"\nfile = "{table}"\n',
                              base=tmp_path / "somewhere-else")
    assert Path(scenario.reference.file) == table


def test_table_linear_and_repeat(tmp_path):
    table = write_csv(tmp_path / "ramp.csv", "time_s,angle_deg\n1.0,0\n2.0,10\n3.0,0\n")
    ref = TableReference(file=str(table), interpolation="linear", repeat=True)
    np.testing.assert_allclose(ref.sample(np.array([1.0, 1.5, 2.0, 2.5, 3.5, 4.5])),
                               np.radians([0.0, 5.0, 10.0, 5.0, 5.0, 5.0]))


def test_table_missing_file_is_a_config_error(tmp_path):
    problem = the_problem('[reference]\nkind = "table"\nfile = "nope.csv"\n', base=tmp_path)
    assert problem.startswith("reference"), problem
    assert "nope.csv" in problem and "does not exist" in problem


def test_table_file_is_required():
    problem = the_problem('[reference]\nkind = "table"\n')
    assert problem.startswith("reference.file"), problem
    assert "required" in problem


BAD_TABLES = {
    # name: (csv text, column the message must name, words it must contain)
    "missing-column": ("time_s,angle\n0,0\n1,1\n", "angle_deg", "missing column"),
    "missing-time": ("t,angle_deg\n0,0\n1,1\n", "time_s", "missing column"),
    "non-increasing": ("time_s,angle_deg\n0,0\n0.2,1\n0.1,2\n", "time_s", "increase"),
    "repeated-time": ("time_s,angle_deg\n0,0\n0,1\n", "time_s", "increase"),
    "nan-angle": ("time_s,angle_deg\n0,0\n0.1,nan\n", "angle_deg", "finite"),
    "empty-angle": ("time_s,angle_deg\n0,0\n0.1,\n", "angle_deg", "finite"),
    "text-angle": ("time_s,angle_deg\n0,0\n0.1,abc\n", "angle_deg", "finite"),
    "nan-time": ("time_s,angle_deg\n0,0\nnan,1\n", "time_s", "finite"),
}


@pytest.mark.parametrize("name", BAD_TABLES)
def test_bad_table_through_a_scenario(tmp_path, name):
    text, column, words = BAD_TABLES[name]
    write_csv(tmp_path / f"{name}.csv", text)
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[reference]\nkind = "table"\nfile = "{name}.csv"\n', encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_scenario(scenario)
    (problem,) = info.value.problems
    assert problem.startswith("reference"), problem
    assert column in problem and words in problem
    assert f"{name}.csv" in problem


@pytest.mark.parametrize("name", BAD_TABLES)
def test_bad_table_directly(tmp_path, name):
    text, column, words = BAD_TABLES[name]
    path = write_csv(tmp_path / f"{name}.csv", text)
    with pytest.raises(ValueError) as info:
        TableReference(file=str(path))
    assert column in str(info.value) and words in str(info.value)


def test_bad_table_row_is_named(tmp_path):
    path = write_csv(tmp_path / "t.csv", "time_s,angle_deg\n0,0\n0.1,1\n0.2,nan\n")
    with pytest.raises(ValueError, match=r"row\(s\)"):
        TableReference(file=str(path))


def test_bad_table_row_number_is_plain(tmp_path):
    path = write_csv(tmp_path / "t.csv", "time_s,angle_deg\n0,0\n0.1,1\n0.2,nan\n")
    with pytest.raises(ValueError) as info:
        TableReference(file=str(path))
    assert "row(s) [3]" in str(info.value)


def test_empty_table_file_names_the_file(tmp_path):
    write_csv(tmp_path / "empty.csv", "")
    problem = the_problem('[reference]\nkind = "table"\nfile = "empty.csv"\n', base=tmp_path)
    assert "empty.csv" in problem


def test_table_edited_in_place_is_read_again(tmp_path):
    path = write_csv(tmp_path / "t.csv", "time_s,angle_deg\n0,1\n1,2\n")
    assert TableReference(file=str(path)).table()[1].tolist() == [1.0, 2.0]
    write_csv(path, "time_s,angle_deg\n0,7\n1,8\n")
    assert TableReference(file=str(path)).table()[1].tolist() == [7.0, 8.0]


def test_gait_missing_file_is_a_config_error(tmp_path):
    problem = the_problem('[reference]\nkind = "gait"\nfile = "missing.mot"\n', base=tmp_path)
    assert "missing.mot" in problem


def test_gait_file_resolved_against_the_scenario_folder(tmp_path):
    with resources.as_file(resources.files("pamsim").joinpath("data/normal_gait.mot")) as src:
        shutil.copyfile(src, tmp_path / "walk.mot")
    path = tmp_path / "gait.toml"
    path.write_text('[reference]\nkind = "gait"\nfile = "walk.mot"\n', encoding="utf-8")
    scenario = load_scenario(path)
    assert Path(scenario.reference.file) == tmp_path / "walk.mot"
    np.testing.assert_array_equal(scenario.reference.samples_deg(), GaitReference().samples_deg())


# --------------------------------------------------------------------------- running


@pytest.mark.parametrize("reference", [SineReference(), TriangleReference(), GaitReference()],
                         ids=lambda r: r.kind)
def test_short_run_has_finite_metrics(reference):
    scenario = Scenario(reference=reference, simulation=SimulationParams(duration_s=0.2))
    result = scenario.run()
    n = round(scenario.simulation.duration_s * scenario.controller.sample_rate_hz)
    assert result.time.shape == (n + 1,)
    assert result.time[-1] == pytest.approx(scenario.simulation.duration_s)
    assert np.all(np.isfinite(result.states))
    metrics = result.metrics()
    for value in metrics.as_dict().values():
        assert math.isfinite(value) and value >= 0.0
    assert metrics.mae_deg >= metrics.rmse_deg


def test_short_run_of_a_table(tmp_path):
    table = write_csv(tmp_path / "t.csv", "time_s,angle_deg\n0,0\n0.1,10\n0.15,5\n")
    scenario = Scenario(reference=TableReference(file=str(table)),
                        simulation=SimulationParams(duration_s=0.2))
    metrics = scenario.run().metrics()
    assert all(math.isfinite(v) for v in metrics.as_dict().values())


def test_run_starts_at_the_given_angle_and_pressure():
    scenario = Scenario(simulation=SimulationParams(duration_s=0.05),
                        start=StartParams(angle_deg=10.0, mean_gauge_pressure_bar=2.0))
    result = scenario.run()
    assert math.degrees(result["theta"][0]) == pytest.approx(10.0)
    atm = scenario.plant.pneumatics.atmospheric_pressure
    mean = 0.5 * (result["p_flexor"][0] + result["p_extensor"][0]) - atm
    assert mean == pytest.approx(2.0 * BAR)


def test_run_overrides_reach_simulate():
    scenario = Scenario(simulation=SimulationParams(duration_s=0.05))
    result = scenario.run(method="heun")
    assert result.stats["method"] == "heun"


# --------------------------------------------------------------------------- parameter rows


def _sections(model: BaseModel, prefix: str = "") -> dict[str, BaseModel]:
    """Every parameter model in a scenario by its TOML section, found from model_fields."""
    out = {}
    for name in type(model).model_fields:
        value = getattr(model, name)
        if not isinstance(value, BaseModel):
            continue
        key = f"{prefix}{name}"
        if any(isinstance(getattr(value, f), BaseModel) for f in type(value).model_fields):
            out.update(_sections(value, f"{key}."))
        else:
            out[key] = value
    return out


DEFAULT = Scenario()
SECTIONS = _sections(DEFAULT)
#: Sections written only when used (tested with the disturbances).
OPTIONAL = ("disturbances.torque", "disturbances.payload", "disturbances.supply",
            "disturbances.sensors", "disturbances.valve", "model")
ALL_FIELDS = [(section, name) for section, model in SECTIONS.items()
              for name in type(model).model_fields if section not in OPTIONAL]


def test_sections_found_from_the_models():
    assert set(SECTIONS) == {"plant.muscle", "plant.joint", "plant.pneumatics", "plant.valve",
                             "controller", "reference", "simulation", "start",
                             "disturbances.torque", "disturbances.payload", "disturbances.supply",
                             "disturbances.sensors", "disturbances.valve", "model"}
    assert len(ALL_FIELDS) == sum(len(type(m).model_fields) for s, m in SECTIONS.items()
                                  if s not in OPTIONAL)


def test_every_field_declares_a_unit_and_a_source():
    models = [Scenario, *(type(m) for m in SECTIONS.values())]
    for model in models:
        for name, info in model.model_fields.items():
            if isinstance(getattr(DEFAULT, name, None), BaseModel) or name == "kind":
                continue
            extra = info.json_schema_extra or {}
            assert extra.get("unit"), f"{model.__name__}.{name} has no unit"
            assert extra.get("source", "").strip(), f"{model.__name__}.{name} has no source"
            assert info.description, f"{model.__name__}.{name} has no description"


def test_parameter_rows_cover_every_field_with_a_value():
    rows = parameter_rows(DEFAULT)
    keys = [row[0] for row in rows]
    assert len(keys) == len(set(keys)), "a parameter appears twice"
    expected_all = {f"{s}.{n}" for s, n in ALL_FIELDS}
    assert set(keys) <= expected_all
    with_value = {f"{s}.{n}" for s, n in ALL_FIELDS if getattr(SECTIONS[s], n) is not None}
    assert with_value <= set(keys)
    # derived defaults are written resolved
    assert "plant.joint.inertia_kgm2" in keys and "start.mean_gauge_pressure_bar" in keys


def test_parameter_rows_cover_every_field():
    keys = {row[0] for row in parameter_rows(DEFAULT)}
    assert keys == {f"{s}.{n}" for s, n in ALL_FIELDS}


def _resolved(section: str, name: str):
    value = getattr(SECTIONS[section], name)
    if section == "plant.joint" and name == "inertia_kgm2" and value is None:
        return DEFAULT.plant.joint.inertia
    if section == "start" and name == "mean_gauge_pressure_bar" and value is None:
        return DEFAULT.start.mean_gauge_pressure(DEFAULT.plant) / BAR
    return value


def _row_params():
    params = []
    for section, name in ALL_FIELDS:
        if _resolved(section, name) is None:
            continue
        params.append(pytest.param(section, name, id=f"{section}.{name}"))
    return params


@pytest.mark.parametrize("section, name", _row_params())
def test_parameter_row_states_value_unit_doc_and_source(section, name):
    rows = {row[0]: row for row in parameter_rows(DEFAULT)}
    key, value, unit, doc, source = rows[f"{section}.{name}"]
    info = type(SECTIONS[section]).model_fields[name]
    assert tomllib.loads(f"v = {value}")["v"] == _resolved(section, name)
    assert unit == info.json_schema_extra["unit"]
    assert doc == info.description
    assert source == info.json_schema_extra["source"]
    assert source.strip()


# --------------------------------------------------------------------------- changed copies


EXAMPLE_SINE = Path(__file__).resolve().parents[1] / "examples" / "knee_sine.toml"


def test_with_values_changes_the_named_fields_only():
    from pamsim import load_scenario

    sine = load_scenario(EXAMPLE_SINE)
    changed = sine.with_values({"plant.muscle.viscous_friction_Ns": 450.0,
                                "reference.period_s": 1.0, "controller.kp_per_rad": 5})
    assert changed.plant.muscle.viscous_friction_Ns == 450.0
    assert changed.reference.period_s == 1.0 and changed.controller.kp_per_rad == 5.0
    # everything else is the loaded scenario's, and the scenario itself is unchanged
    assert changed.plant.muscle.model_copy(update={"viscous_friction_Ns": 300.0}) == \
        sine.plant.muscle
    assert changed.plant.valve == sine.plant.valve and changed.simulation == sine.simulation
    assert changed.reference.low_deg == sine.reference.low_deg
    assert sine.plant.muscle.viscous_friction_Ns == MuscleParams().viscous_friction_Ns
    assert sine.reference.period_s == 2.0
    # what was not given stays unset (tune reads whether a [reference] table was given)
    assert "reference" in changed.model_fields_set and "disturbances" not in \
        changed.model_fields_set
    # the same values written in the file give the same scenario
    text = EXAMPLE_SINE.read_text().replace("period_s = 2.0", "period_s = 1.0")
    assert "period_s = 1.0" in text
    text += "\n[plant.muscle]\nviscous_friction_Ns = 450.0\n[controller]\nkp_per_rad = 5.0\n"
    assert parse_scenario(text) == changed


@pytest.mark.parametrize("values, expected", [
    ({"plant.muscle.viscous_friction_Ns": -450.0},
     "plant.muscle.viscous_friction_Ns = -450.0: out of range; allowed [0.0, 100000.0] N s"),
    ({"plant.valve.max_area_mm2": 0.0}, "plant.valve.max_area_mm2 = 0.0: out of range; "
                                         "allowed [0.01, 2000.0] mm^2"),
    ({"plant.musle.radius_mm": 3.0}, "plant.musle: unknown key"),
    ({"controller.kp": 1.0}, "controller.kp: unknown key"),
    ({"reference.stride_s": 1.0}, "reference.stride_s: unknown key"),  # a sine has none
    ({"plant.muscle.radius_mm.x": 1.0}, "plant.muscle.radius_mm is a value, not a table"),
    ({"plant.muscle.radius_mm": "4"}, "unit mm; allowed [0.5, 100.0] mm"),
    ({"": 1.0}, "not a dotted key"),
])
def test_with_values_refuses_what_a_file_would_refuse(values, expected):
    from pamsim import load_scenario

    with pytest.raises(ConfigError) as info:
        load_scenario(EXAMPLE_SINE).with_values(values)
    assert expected in str(info.value) and "knee-sine (with_values)" in str(info.value)


def test_with_values_replaces_a_whole_table_and_keeps_dotted_table_keys():
    base = Scenario()
    gait = base.with_values({"reference": {"kind": "gait", "stride_s": 0.9},
                             "controller": {"kind": "sliding-mode"},
                             "controller.surface_slope_per_s": 30.0,
                             "model.values.joint.payload_kg": 1.0})
    assert gait.reference == GaitReference(stride_s=0.9)
    assert gait.controller.kind == "sliding-mode" and gait.controller.surface_slope_per_s == 30.0
    assert gait.model.values == {"joint.payload_kg": 1.0}
    assert gait.controller_model().joint.payload_kg == 1.0
    assert base.reference.kind == "sine"


def test_a_scenario_changed_out_of_range_never_runs():
    """Cv = -450 N s was accepted by pydantic's model_copy and failed 68 ms into the run;
    now every way of changing a value refuses it, naming the field, unit and range."""
    base = Scenario()
    with pytest.raises(ConfigError, match=r"viscous_friction_Ns = -450.0: out of range; "
                                          r"allowed \[0.0, 100000.0\] N s"):
        base.plant.muscle.model_copy(update={"viscous_friction_Ns": -450.0})
    muscle = base.plant.muscle
    with pytest.raises(ConfigError, match="muscle.viscous_friction_Ns"):
        base.plant.model_copy(update={"muscle": {**muscle.model_dump(),
                                                 "viscous_friction_Ns": -450.0}})
    with pytest.raises(ConfigError, match="unknown key"):
        base.model_copy(update={"plantt": base.plant})
    # a valid update is the value validation gives
    copied = base.plant.model_copy(update={"valve": {"max_area_mm2": 20.0}})
    assert copied.valve == base.plant.valve.model_copy(update={"max_area_mm2": 20.0})
    assert copied.valve.max_area_mm2 == 20.0 and copied.muscle is base.plant.muscle
    assert base.model_copy() == base and base.model_copy(deep=True) == base


def test_defaults_for_a_table_reference_name_the_file_to_give(tmp_path):
    from pamsim.checks.files import check_file
    from pamsim.scenarios import dump_defaults

    text = dump_defaults("table")
    assert '# file = "angles.csv"' in text and "time_s,angle_deg" in text
    path = tmp_path / "table.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"reference.file: required"):
        check_file(path)
    shutil.copy(Path(__file__).resolve().parents[1] / "examples" / "step_table.csv",
                tmp_path / "angles.csv")
    path.write_text(text.replace('# file = "angles.csv"', 'file = "angles.csv"'))
    filled = check_file(path)
    assert "table reference" in filled.summary
    scenario = load_scenario(path)
    # every other value is the sine scenario's defaults
    expected = Scenario().with_values({"reference": {"kind": "table",
                                                     "file": str(tmp_path / "angles.csv")}})
    assert scenario.plant == expected.plant and scenario.controller == expected.controller
    assert scenario.simulation == expected.simulation
    assert scenario.reference.interpolation == "hold" and not scenario.reference.repeat
    # the start angle stays derived: the table's first angle
    assert scenario.start.angle_deg is None


@pytest.mark.parametrize("kind", ["square", "triangle", "sine", "gait"])
def test_defaults_of_a_shape_load_as_they_are(kind):
    from pamsim.scenarios import dump_defaults

    assert parse_scenario(dump_defaults(kind)).reference.kind == kind


def test_defaults_refuse_an_unknown_kind():
    from pamsim.scenarios import dump_defaults

    with pytest.raises(ValueError, match="unknown kind 'spiral'; choose from square"):
        dump_defaults("spiral")


def test_check_of_a_knee_file_names_the_command_that_runs_it(capsys):
    from pamsim.cli import main

    assert main(["check", str(EXAMPLE_SINE)]) == 0
    out = capsys.readouterr().out
    assert f"run it with `pamsim run {EXAMPLE_SINE} --out DIR`" in out
    assert out.count("run it with") == 1


def test_defaults_command_prints_the_table_template(capsys):
    from pamsim.cli import main

    assert main(["defaults", "--reference", "table"]) == 0
    out = capsys.readouterr().out
    assert 'kind = "table"' in out and '# file = "angles.csv"' in out
