"""Proportional pressure regulator (a Festo VPPM / VPPE class valve) feeding one chamber.

A proportional pressure regulator takes a set-point signal (a voltage) and holds
its outlet at the matching pressure with an internal pressure loop: a pilot
stage sets a control pressure, and a main stage fills the outlet from the supply
or vents it to the atmosphere until the outlet pressure equals it. Modelled as

1. **command to set pressure** (:func:`set_pressure`): ``p_set = G (u - u0)``
   above a dead zone ``u0`` (the regulator vents fully below it, a VPPM's
   "zero-point suppression"), saturated at the top of its range and at supply;
2. **transport delay** of the command (applied to the command signal, see
   :func:`pamsim.run.rig.delayed_commands`; optionally longer for a step that starts from
   an empty regulator, by a stated model: ``T_d + T_e exp(-p / p_e)`` with ``p`` the set
   pressure held before the step, :func:`pamsim.run.rig.regulator_commands`), and **set-point hysteresis** with a slow
   **drift** (:func:`set_point_play`, off by default): the set point the regulator
   holds lags the command by half a band in the direction it last moved (a play
   operator), so that a pressure reached from above settles above the static map and
   one reached from below settles under it, and the offset relaxes towards the map
   with a time constant of its own (the slow drift after a falling step);
3. **pilot lag** (:func:`pilot_rate`): the control pressure follows the set
   pressure with a first-order lag whose time constant differs for filling and
   exhausting, its rate limited (:func:`slew_limited`, off by default) to a rising
   and a falling slew rate of its own: a regulator whose pressure climbs at about the
   same rate whatever the size of the step (records of VPPM-class units show it) is
   slew-rate limited, not a first-order lag or a flow limit;
4. **main stage** (:func:`regulator_mass_flow`): the outlet follows the control
   pressure with the main stage's own time constant, the flow that takes
   (``V (p_c - p) / (R T tau_m)``) limited by the regulator's flow capacity
   (ISO 6358 sonic conductances of the fill path 1 -> 2 and of the exhaust path
   2 -> 3), so a large chamber fills and vents at the regulator's flow limits and
   a small one follows the pilot.

Gauge pressures unless a name says absolute; SI units.

References
----------
.. [1] Festo, "Proportional pressure regulators VPPM", datasheet (setpoint 0-10 V,
   pressure regulation range, standard nominal flow rate).
.. [2] ISO 6358-1:2013 (flow-rate characteristics: sonic conductance and critical
   pressure ratio), ISO 8778:2003 (standard reference atmosphere).
.. [3] E. Richer, Y. Hurmuzlu, "A high performance pneumatic force actuator system:
   Part I", ASME J. Dyn. Sys. Meas. Control 122(3), 2000 (valve and chamber models).
"""
from numba import njit

from pamsim.laws.iso6358 import iso6358_flow_function, iso6358_mass_flow


@njit(cache=True, error_model="numpy")
def set_pressure(command, gain, dead_zone, highest):
    """Set (gauge) pressure [Pa] of a set-point signal ``command`` (e.g. volts).

    ``gain`` [Pa per unit of command] above ``dead_zone`` (0 below it), saturated
    at ``highest`` [Pa] (the top of the range, or the supply's gauge pressure).
    """
    above = command - dead_zone
    if above <= 0.0:
        return 0.0
    return min(gain * above, highest)


@njit(cache=True, error_model="numpy")
def pilot_rate(control, target, fill_time_constant, exhaust_time_constant):
    """d(control)/dt [Pa/s] of the pilot stage: a first-order lag towards ``target``.

    The time constant [s] is ``fill_time_constant`` while the control pressure
    rises, ``exhaust_time_constant`` while it falls (both > 0).
    """
    tau = fill_time_constant if target > control else exhaust_time_constant
    return (target - control) / tau


@njit(cache=True, error_model="numpy")
def slew_limited(rate, rise_limit, fall_limit):
    """A pressure rate [Pa/s] limited to rise at most ``rise_limit`` and to fall at most
    ``fall_limit`` [Pa/s, both >= 0; 0 sets no limit on that side].

    The slew-rate limit of an amplifier or a pilot valve: within the limits the rate
    is the lag's own, and a large step is followed at the limiting rate, so that steps
    of any size climb (or fall) at the same rate once they are large enough.
    """
    if rise_limit > 0.0 and rate > rise_limit:
        return rise_limit
    if fall_limit > 0.0 and rate < -fall_limit:
        return -fall_limit
    return rate


@njit(cache=True, error_model="numpy")
def regulator_mass_flow(pressure, control_absolute, volume, time_constant, gas_constant,
                        supply, atmosphere, fill_conductance, exhaust_conductance,
                        critical_ratio, laminar_ratio, temperature):
    """Net mass flow [kg/s] of the main stage into the outlet chamber at ``pressure`` [Pa abs].

    The flow that brings the chamber's pressure to ``control_absolute`` with the
    main stage's ``time_constant`` [s], ``V (p_c - p) / (R T tau_m)`` for a chamber of
    ``volume`` [m^3], is limited by what the fill path passes from ``supply`` (p_c > p)
    or the exhaust path passes to ``atmosphere`` (p_c < p), conductances in
    m^3/(s Pa) (ISO 6358, subsonic index 0.5).
    """
    demand = volume * (control_absolute - pressure) / (gas_constant * temperature
                                                       * time_constant)
    if demand >= 0.0:
        return min(demand, iso6358_mass_flow(supply, pressure, fill_conductance, critical_ratio,
                                             laminar_ratio, temperature, 0.5))
    return max(demand, -iso6358_mass_flow(pressure, atmosphere, exhaust_conductance,
                                          critical_ratio, laminar_ratio, temperature, 0.5))


def conductance_from_nominal_flow(flow_l_min: float, critical_ratio: float,
                                  upstream_gauge: float = 6.0e5, drop: float = 1.0e5,
                                  atmosphere: float = 1.0e5) -> float:
    """ISO 6358 sonic conductance C [m^3/(s Pa)] of a catalogue's standard nominal flow.

    Valve makers rate flow in normal litres per minute (ISO 8778) from 6 bar gauge
    to 5 bar gauge; with the critical ratio ``b`` the subsonic ISO 6358 law gives
    ``q = C p_up phi((p_up - drop) / p_up)`` (normal volume flow, air at 20 deg C),
    so ``C = q / (p_up phi)``.

    Parameters
    ----------
    flow_l_min : float
        Standard nominal flow [l/min, ANR].
    critical_ratio : float
        b [-].
    upstream_gauge, drop, atmosphere : float
        Rating conditions [Pa]: upstream gauge pressure, pressure drop, atmosphere.
    """
    upstream = upstream_gauge + atmosphere
    phi = iso6358_flow_function((upstream - drop) / upstream, critical_ratio, 0.999, 0.5)
    return flow_l_min * 1.0e-3 / 60.0 / (upstream * phi)


def set_point_play(times, commands, half_width: float, drift_time: float, before: float):
    """The set point a regulator with hysteresis holds for a held command signal.

    A play (backlash) operator of half-width ``half_width`` (in the command's unit):
    the held set point ``y`` stays while the command ``u`` moves within ``y +-
    half_width`` and is dragged along at that distance beyond it, so that it lies
    ``half_width`` below a command reached from below and above one reached from above
    (a band of ``2 half_width`` in the regulator's static map). With ``drift_time`` > 0
    [s] the offset ``y - u`` decays towards 0 over each interval by ``exp(-dt /
    drift_time)`` (the slow drift of a regulator's outlet towards its map after a step);
    0 keeps it. ``commands`` are held from each of ``times`` on; the signal is at rest
    at ``before`` ahead of the first sample (the set point starts on it).

    Returns
    -------
    ndarray
        The held set point per sample (``commands`` itself for ``half_width`` = 0).
    """
    import numpy as np

    times = np.asarray(times, dtype=np.float64)
    commands = np.asarray(commands, dtype=np.float64)
    if half_width <= 0.0:
        return commands.copy()
    out = np.empty_like(commands)
    held = before
    for k in range(commands.size):
        if k > 0 and drift_time > 0.0:
            previous = commands[k - 1]
            held = previous + (held - previous) * np.exp(-(times[k] - times[k - 1]) / drift_time)
        held = min(max(held, commands[k] - half_width), commands[k] + half_width)
        out[k] = held
    return out
