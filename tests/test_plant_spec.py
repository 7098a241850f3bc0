"""The plant protocol: each plant's spec agrees with its compiled module, and a spec that
contradicts itself is refused."""
import numpy as np
import pytest

from pamsim import KneeParams, PIDParams, SineReference, simulate
from pamsim.plants import knee, rig
from pamsim.plants.layout import Layout
from pamsim.plants.spec import PlantSpec, Tracked, signals


@pytest.mark.parametrize("plant", [knee, rig], ids=["knee", "rig"])
def test_the_spec_is_what_the_compiled_module_holds(plant):
    spec = plant.SPEC
    assert spec.module == plant.__name__ and spec.kind == plant.KIND
    assert spec.n_states == plant.N_STATES and spec.state_names == plant.STATE_NAMES
    assert spec.n_commands == plant.N_INPUTS
    assert spec.n_measurements == plant.N_MEASUREMENTS
    assert spec.n_reference_columns == plant.N_REFERENCE
    assert tuple(t.state for t in spec.tracked) == plant.TRACKED_STATES
    assert tuple(t.display_scale for t in spec.tracked) == plant.TRACKED_SCALES
    assert spec.output_names == plant.OUTPUT_NAMES and len(spec.layout) == plant.N_PARAMS
    assert dict(spec.failures) == plant.FAILURES
    assert plant.inputs_of(np.array([0.25, -0.5])) == (0.25, -0.5)[:spec.n_commands]


def test_a_result_reads_its_names_and_units_from_the_spec():
    result = simulate(KneeParams(), PIDParams(), SineReference(), duration=0.2)
    assert result.spec is knee.SPEC
    assert result.names[1:1 + knee.SPEC.n_states] == knee.SPEC.state_names
    assert result.unit("p_flexor") == "Pa" and result.unit("force_flexor") == "N"
    np.testing.assert_array_equal(result["error"], result["reference"] - result["theta"])


def _spec(**changes):
    fields = dict(kind="toy", module="toy", states=signals(("x", "v"), ("m", "m/s")),
                  commands=signals(("u",), ("-",)), measurements=signals(("x",), ("m",)),
                  tracked=(Tracked("x", 0, "mm", 1e3, (0, 1, 2)),), outputs=(),
                  failures={1: "not finite"}, layout=Layout(()))
    return PlantSpec(**{**fields, **changes})


def test_a_spec_that_contradicts_itself_is_refused():
    assert _spec().state_index("v") == 1
    with pytest.raises(KeyError, match="no state 'w'; states: x, v"):
        _spec().state_index("w")
    with pytest.raises(ValueError, match="states names repeat"):
        _spec(states=signals(("x", "x"), ("m", "m")))
    with pytest.raises(ValueError, match="tracked 'v' is not state 0"):
        _spec(tracked=(Tracked("v", 0, "mm", 1e3, (0, 1, 2)),))
    with pytest.raises(ValueError, match="reference columns"):
        _spec(tracked=(Tracked("x", 0, "mm", 1e3, (0, 1, 3)),))
