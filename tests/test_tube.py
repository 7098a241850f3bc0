"""The tube between valve and muscle: a dead volume beside each muscle's, on the knee and on
the leg, by hand and by the mass balance."""
import math

import numpy as np

from pamsim import KneeParams, SineReference, simulate
from pamsim.params import ValveParams
from pamsim.plants import knee

TUBE = ValveParams(tube_length_m=1.5, tube_bore_mm=4.0)


def test_the_tube_volume_by_hand():
    assert TUBE.tube_volume == math.pi * 0.002 ** 2 * 1.5
    assert ValveParams().tube_volume == 0.0  # the paper's valve sits at the muscle


def test_a_tube_slows_the_pressure_of_a_closed_moving_muscle_by_its_volume_share():
    """With the valve closed (no flow), dp/dt = -n p V' / V: a tube adds to V and not to V',
    so the rate scales by V / (V + V_tube)."""
    plain, tubed = knee.pack(KneeParams()), knee.pack(KneeParams(valve=TUBE))
    x = np.zeros(knee.N_STATES)
    x[knee.THETA], x[knee.OMEGA] = 0.3, 2.0
    x[knee.P_FLEXOR], x[knee.P_EXTENSOR] = 4.0e5, 3.0e5
    rates = []
    for p in (plain, tubed):
        dx = np.empty(knee.N_STATES)
        knee.rhs_into(0.0, x, (0.0, 0.0), p, dx)
        rates.append(dx)
    y = np.empty(knee.N_OUTPUTS)
    knee.outputs_into(x, (0.0, 0.0), plain, y)
    for state, volume in ((knee.P_FLEXOR, y[6]), (knee.P_EXTENSOR, y[7])):
        assert rates[0][state] != 0.0
        np.testing.assert_allclose(rates[1][state] / rates[0][state],
                                   volume / (volume + TUBE.tube_volume), rtol=1e-12)
    np.testing.assert_array_equal(rates[0][:2], rates[1][:2])  # the same forces now


def test_the_air_in_muscle_and_tube_balances_the_air_that_flowed_in():
    """Isothermal: p (V + V_tube) / (R T) changes by the integrated mass flow, over a run."""
    plant = KneeParams(valve=TUBE)
    result = simulate(plant, knee_pid(), SineReference(), duration=2.0)
    rt = plant.pneumatics.gas_constant_J_kgK * plant.pneumatics.temperature_K
    for side in ("flexor", "extensor"):
        mass = result[f"p_{side}"] * (result[f"volume_{side}"] + TUBE.tube_volume) / rt
        np.testing.assert_allclose(mass - mass[0], result[f"air_in_{side}"], rtol=0,
                                   atol=1e-6 * mass[0])


def test_a_tube_on_the_legs_valve_adds_the_same_dead_volume():
    from pamsim.params.leg import DEFAULT_PAIRS, LegParams
    from pamsim.plants import leg

    plain = LegParams()
    tubed = LegParams(pairs=tuple(pair.model_copy(update={"valve": TUBE})
                                  for pair in DEFAULT_PAIRS))
    p0, p1 = leg.pack(plain), leg.pack(tubed)
    x = leg.start_state(plain, p0, np.radians([4.0, -30.0, -2.0]))
    x[leg.QD:leg.QD + 3] = (1.0, -2.0, 0.5)
    d0, d1 = np.empty(leg.N_STATES), np.empty(leg.N_STATES)
    leg.rhs_into(0.0, x, (0.0,) * 4, p0, d0)
    leg.rhs_into(0.0, x, (0.0,) * 4, p1, d1)
    from pamsim.plants.muscle import muscle_volume

    for m in range(8):
        eps, _ = leg.muscle_kinematics(p0, m, x[leg.Q:leg.Q + 3], x[leg.QD:leg.QD + 3])
        volume = muscle_volume(p0, leg.MUSCLE_BASES[m], eps)
        assert d0[leg.P0 + m] != 0.0
        np.testing.assert_allclose(d1[leg.P0 + m] / d0[leg.P0 + m],
                                   volume / (volume + TUBE.tube_volume), rtol=1e-12)


def knee_pid():
    from pamsim import PIDParams

    return PIDParams()
