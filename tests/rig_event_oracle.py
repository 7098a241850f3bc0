"""Test oracle: the single-muscle rig solved by located events with solve_ivp.

This is pamsim's former rig solver, kept beside the tests as an independent
reference for the compiled rig plant (:mod:`pamsim.plants.rig`): the load rests on
its stop while the pressure rises in the rest volume, and the phases switch on
events located by ``solve_ivp`` (lift-off when ``f(p, 0) = M g``, landing when
``eps`` returns to 0 while falling), integrated with tight tolerances. It knows
only the paper's load (a mass on a stop at the rest length), an ideal valve
opened at t = 0 and the Tondu-Lopez law.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from pamsim.laws.chamber import pressure_rate
from pamsim.laws.flow import orifice_mass_flow
from pamsim.laws.geometry import volume, volume_rate
from pamsim.laws.iso6358 import iso6358_mass_flow
from pamsim.laws.muscle import dynamic_force, tondu_lopez_force
from pamsim.params import RigParams
from pamsim.run.rig import checked_supply


@dataclass(frozen=True)
class RigResult:
    """Signals of a rig test (SI): time, contraction, length, pressure (absolute)."""

    time: np.ndarray
    contraction: np.ndarray
    length: np.ndarray
    pressure: np.ndarray
    lift_off_time: float | None


def _mass_flow(supply_pressure, pressure, rig: RigParams) -> float:
    """Mass flow from the supply into the muscle through the open valve [kg/s]."""
    g, v = rig.pneumatics, rig.valve
    if v.flow_law == "iso6358":
        return iso6358_mass_flow(supply_pressure, pressure, v.sonic_conductance,
                                 v.critical_ratio, g.laminar_ratio, g.temperature_K,
                                 v.subsonic_exponent)
    return orifice_mass_flow(supply_pressure, pressure, v.max_area, v.discharge_coefficient,
                             g.gas_constant_J_kgK, g.temperature_K, g.heat_capacity_ratio,
                             g.laminar_ratio)


def _supply_function(rig: RigParams, supply):
    """``supply(t)`` [Pa, absolute]: the rig's constant supply, or a measured trace."""
    if supply is None:
        constant = rig.pneumatics.supply_pressure
        return lambda t: constant
    supply_times, supply_pressures = checked_supply(supply)
    return lambda t: float(np.interp(t, supply_times, supply_pressures))


def simulate_rig(rig: RigParams, samples: int = 1001, *, times=None,
                 supply=None) -> RigResult:
    """Simulate one rig test from rest at atmospheric pressure; the valve opens at t = 0.

    Parameters
    ----------
    rig : RigParams
        The test.
    samples : int
        Number of output samples, evenly spaced over ``[0, rig.duration_s]``
        (used when ``times`` is not given).
    times : array_like, optional
        Output times [s], strictly increasing, instead of the even grid: the run
        ends at ``times[-1]`` (``rig.duration_s`` is not used). Times before 0 are
        before the valve opens and give the rest state (rest length, atmospheric
        pressure).
    supply : (array_like, array_like), optional
        A measured supply pressure ``(times [s], pressures [Pa, absolute])``,
        linearly interpolated and held beyond its ends, instead of the constant
        ``rig.pneumatics.supply_pressure``.

    Returns
    -------
    RigResult
        At the requested times (or the grid); ``lift_off_time`` None if the load
        never leaves the stop.

    Raises
    ------
    ValueError
        For times that do not increase, a bad supply trace, or a valve with an
        opening lag (``bandwidth_hz``), which the rig does not model.
    RigSimulationError
        If the integration fails or the load chatters on its stop (a
        :class:`~pamsim.run.simulation.SimulationError`, so a RuntimeError).
    """
    m, g = rig.muscle, rig.pneumatics
    if rig.valve.bandwidth_hz is not None:
        raise ValueError("valve.bandwidth_hz: the rig model opens its valve at once at t = 0; "
                         "an opening lag is not modelled here (leave bandwidth_hz empty)")
    weight = rig.load_kg * rig.gravity_m_s2
    geometry = (m.radius, m.braid_angle, m.rest_length)
    gas = (g.gas_constant_J_kgK, g.temperature_K, g.polytropic_index)
    friction = (m.viscous_friction_Ns, m.coulomb_friction_N, m.friction_rate_width_per_s)
    supply_at = _supply_function(rig, supply)
    if times is None:
        requested = None
        times = np.linspace(0.0, rig.duration_s, samples)
    else:
        requested = np.asarray(times, dtype=np.float64)
        if requested.ndim != 1 or requested.size == 0 or not np.all(np.isfinite(requested)):
            raise ValueError("times must be a non-empty 1-D array of finite times [s]")
        if np.any(np.diff(requested) <= 0.0):
            raise ValueError("times must increase strictly")
        times = requested[requested > 0.0]
        if times.size == 0:  # every time is before the valve opens
            rest = np.zeros(requested.size)
            return RigResult(requested, rest, m.rest_length + rest,
                             np.full(requested.size, g.atmospheric_pressure), None)
    end_time = float(times[-1])

    def on_stop(t, y):
        return [pressure_rate(y[0], volume(0.0, *geometry), 0.0,
                              _mass_flow(supply_at(t), y[0], rig), *gas)]

    def lifted(t, y):
        eps, rate, pressure = y
        force = dynamic_force(pressure - g.atmospheric_pressure, eps, rate, m.radius,
                              m.braid_angle, m.correction_k, *friction)
        return [rate, (force - weight) / (rig.load_kg * m.rest_length),
                pressure_rate(pressure, volume(eps, *geometry), volume_rate(eps, rate, *geometry),
                              _mass_flow(supply_at(t), pressure, rig), *gas)]

    def lift_off(t, y):
        return tondu_lopez_force(y[0] - g.atmospheric_pressure, 0.0, m.radius, m.braid_angle,
                                 m.correction_k) - weight

    lift_off.terminal, lift_off.direction = True, 1.0

    def landing(t, y):
        return y[0]

    landing.terminal, landing.direction = True, -1.0

    def can_lift(pressure):
        return tondu_lopez_force(pressure - g.atmospheric_pressure, 0.0, m.radius, m.braid_angle,
                                 m.correction_k) > weight

    t, eps, rate, pressure = 0.0, 0.0, 0.0, g.atmospheric_pressure
    out_t, out_eps, out_p = [np.array([0.0])], [np.array([0.0])], [np.array([pressure])]
    lift_off_time, switches = None, 0
    while t < end_time:
        window = times[times > t]
        if can_lift(pressure):  # lifted: until the load lands on the stop again
            sol = solve_ivp(lifted, (t, end_time), [eps, rate, pressure], t_eval=window,
                            events=landing, rtol=1e-9, atol=[1e-12, 1e-10, 1e-3], method="LSODA")
            y = np.asarray(sol.y, dtype=float).reshape(3, -1)
            eps_trace, pressure_trace = y[0], y[2]
            end_state = sol.y_events[0][0] if sol.status == 1 else sol.y[:, -1]
            eps, rate, pressure = 0.0, 0.0, float(end_state[2])  # inelastic landing
        else:  # on the stop: until the force exceeds the weight
            sol = solve_ivp(on_stop, (t, end_time), [pressure], t_eval=window,
                            events=lift_off, rtol=1e-9, atol=[1e-3])
            y = np.asarray(sol.y, dtype=float).reshape(1, -1)
            eps_trace, pressure_trace = np.zeros(y.shape[1]), y[0]
            pressure = float(sol.y_events[0][0][0] if sol.status == 1 else sol.y[0, -1])
            pressure = np.nextafter(pressure, np.inf)  # just past lift-off
            if sol.status == 1 and lift_off_time is None:
                lift_off_time = float(sol.t_events[0][0])
        if not sol.success:
            raise RuntimeError(str(sol.message), float(sol.t[-1]),
                                     {"contraction": float(eps_trace[-1]) if eps_trace.size
                                      else eps, "pressure": float(sol.y[-1, -1])})
        out_t.append(np.asarray(sol.t))
        out_eps.append(np.asarray(eps_trace))
        out_p.append(np.asarray(pressure_trace))
        if sol.status != 1:
            break
        t = float(sol.t_events[0][0])
        switches += 1
        if switches > 10000:
            raise RuntimeError("the load chatters on its stop", t,
                                     {"contraction": 0.0, "pressure": pressure})
    time = np.concatenate(out_t)
    contraction = np.concatenate(out_eps)
    pressure_trace = np.concatenate(out_p)
    time, index = np.unique(time, return_index=True)
    contraction, pressure_trace = contraction[index], pressure_trace[index]
    if requested is not None:  # back to the requested times: 0 only if asked, rest before it
        after = requested > 0.0
        rows = np.searchsorted(time, requested[after])
        if rows.size and (np.any(rows >= time.size) or np.any(time[rows] != requested[after])):
            raise RuntimeError("the integration did not reach every requested "
                                     "time", float(time[-1]),
                                     {"contraction": float(contraction[-1]),
                                      "pressure": float(pressure_trace[-1])})
        full_eps = np.zeros(requested.size)
        full_pressure = np.full(requested.size, g.atmospheric_pressure)
        full_eps[after], full_pressure[after] = contraction[rows], pressure_trace[rows]
        time, contraction, pressure_trace = requested, full_eps, full_pressure
    return RigResult(time, contraction, m.rest_length * (1.0 - contraction), pressure_trace,
                     lift_off_time)
