"""The knee under its PID as plain C (pamsim.studies.c_bench): the same run as the engine's.

Built with the system's C compiler; the angles at every control instant agree with the
compiled path's to 1e-9 deg (the two compilers round in their own order), for two
tableaus and a plant other than the default. Without a compiler the test is skipped, except
in CI (``CI`` set), whose machine installs one (.ci/run). Nothing is timed here: `pamsim
bench` prints the ratios.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from pamsim import KneeParams, PIDParams, SineReference, SquareReference
from pamsim.run.simulation import prepare_closed_loop, resolve_method, run_prepared
from pamsim.studies import c_bench


@pytest.fixture(scope="module")
def have_compiler():
    if c_bench.compiler() is None:
        if os.environ.get("CI"):
            pytest.fail("the C benchmark's test must run in CI: no C compiler")
        pytest.skip("no C compiler")


@pytest.mark.parametrize("method, plant, reference", [
    ("rk3", KneeParams(), SineReference()),
    ("rk4", KneeParams(joint=KneeParams().joint.model_copy(update={"payload_kg": 0.5})),
     SquareReference())], ids=["rk3-sine", "rk4-square-payload"])
def test_the_c_program_is_the_engines_run(have_compiler, tmp_path, method, plant, reference):
    run = prepare_closed_loop(plant, PIDParams(), reference, duration=4.0, time_step=5e-4)
    engine = run_prepared(run, method)
    timing = c_bench.time_c(run, resolve_method(method), repeats=1, workdir=tmp_path)
    assert timing.seconds > 0.0 and timing.compiler.endswith("-O3 -march=native")
    assert np.max(np.abs(np.degrees(timing.theta - engine["theta"]))) < 1e-9


def test_what_the_c_program_does_not_model_is_refused(have_compiler):
    from pamsim.controllers.sliding_mode import SlidingModeParams

    run = prepare_closed_loop(KneeParams(), SlidingModeParams(), SineReference(), duration=0.1,
                              time_step=1e-3)
    with pytest.raises(ValueError, match="runs the PID only"):
        c_bench.time_c(run, resolve_method("rk3"))
    from pamsim.params.knee import ValveParams

    run = prepare_closed_loop(KneeParams(valve=ValveParams(flow_law="iso6358")), PIDParams(),
                              SineReference(), duration=0.1, time_step=1e-3)
    assert "orifice law" in c_bench.supported(run)
