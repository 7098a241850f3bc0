"""The scenario's PID loop in the frequency domain: poles, margins, bandwidth, before any run.

:func:`analyse_loop` linearises the scenario's knee about a rest state
(:func:`pamsim.interop.control.linearise`), samples it with a zero-order hold at the
PID's rate, closes the discrete PID of :mod:`pamsim.controllers.pid` around it (its
derivative filter included; :func:`pamsim.interop.control.pid_system`) and reports,
for two linear models of the friction:

- ``rest``: the smoothed Coulomb term's slope ``Cc / w`` counts as viscous friction
  (the knee holding still, joint rate well below ``w l0 / Rp``);
- ``motion``: it does not (the Coulomb force saturated at ``Cc``, as while tracking).

Whether the loop *oscillates* is measured on a run (:func:`pamsim.checks.diagnostics.oscillation`,
the definition ``run`` and ``compare`` use too): ``analyse_loop(..., measure=True)``, as
``pamsim analyse`` calls it, runs the scenario and reports that verdict beside the linear
one, with a sentence on how they relate (:func:`verdict_text`): a loop linearised as
unstable in motion whose nonlinear run settles into a small limit cycle is reported as
exactly that.

For each: the open-loop poles (valve closed) and the mechanical mode, the closed-loop
poles as continuous-time equivalents ``s = ln(z) / Ts`` with frequency and damping
ratio, the least damped one, the gain and phase margins of the loop broken at the valve
command, and the closed-loop bandwidth from reference to angle (for a stable loop only:
an unstable one has no steady sinusoidal response). Loop quantities use the
motion model without the co-contraction mode, which the angle loop does not see: it
stays at s = 0 in closed loop (any mean pressure is held), reported apart. A pair of
3/3 valves is driven as pamsim's PID drives it, mirrored (``command_extensor =
-command_flexor``), so the loop is broken at the one command of either layout, and a
positive ``valve_side`` is a step that fills the flexor and empties the extensor.

The margins and the bandwidth are found here from the loop's frequency response (sign
changes on a dense grid, refined by Brent's method); the tests check them against
:func:`control.stability_margins` and against the closed loop's poles.
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import brentq

from pamsim.interop.control import (
    INPUT,
    closed_loop,
    linearise,
    operating_point,
    pid_system,
    single_command,
)
from pamsim.params import BAR
from pamsim.studies import analysis

#: The two friction models, in report order: (key of the linearisation, description).
REGIMES = {
    "rest": ("rest", "holding still: the smoothed Coulomb friction's slope Cc / w counts as "
                     "viscous friction (joint rate well below w l0 / Rp)"),
    "motion": ("sliding", "in motion: the Coulomb force saturated at Cc, no slope (joint rate "
                          "well above w l0 / Rp, as while tracking)"),
}
GRID_POINTS = 4000


@dataclass(frozen=True)
class LoopModel:
    """One friction model of the loop: the systems behind its part of the report."""

    key: str
    plant: ct.StateSpace          # continuous, motion states (co-contraction removed)
    full_plant: ct.StateSpace     # continuous, pressure states
    loop: ct.StateSpace           # discrete loop gain at the valve command, -C_y P
    closed: ct.StateSpace         # discrete closed loop, theta_ref -> theta, valve_command
    report: dict


@dataclass(frozen=True)
class LoopAnalysis:
    """What ``pamsim analyse`` computes: the JSON document and the systems it came from."""

    document: dict
    models: dict[str, LoopModel]
    sample_period: float


def _pole_entry(s: complex) -> dict:
    s = complex(s)
    magnitude = abs(s)
    if not math.isfinite(magnitude):  # z = 0, a deadbeat pole: no continuous equivalent
        return {"real_per_s": None, "imag_per_s": None, "frequency_hz": None,
                "damping_ratio": None}
    return {"real_per_s": s.real, "imag_per_s": s.imag, "frequency_hz": magnitude / (2 * math.pi),
            "damping_ratio": None if magnitude == 0.0 else -s.real / magnitude}


def pole_table(poles) -> list[dict]:
    """Poles [1/s] as JSON entries, one per conjugate pair (upper half) or real pole.

    A pole within 1e-9 of the largest one's magnitude is the rounding of an exact zero
    (the air-mass integrators) and is written as 0.
    """
    poles = np.asarray(poles, dtype=complex)
    poles = np.where(np.abs(poles) < 1e-9 * np.max(np.abs(poles), initial=0.0), 0.0, poles)
    kept = [p for p in poles if p.imag >= 0.0]
    return [_pole_entry(p) for p in sorted(kept, key=lambda p: (abs(p), p.real))]


def equivalent_s(z_poles, sample_period: float) -> np.ndarray:
    """Continuous-time equivalents ``s = ln(z) / Ts`` of discrete poles [1/s]."""
    z = np.asarray(z_poles, dtype=complex)
    with np.errstate(divide="ignore"):
        return np.log(z) / sample_period


def least_damped(s_poles) -> dict:
    """The oscillatory pole of least damping ratio, else the real pole nearest instability."""
    s = np.asarray(s_poles, dtype=complex)
    moving = s[np.abs(s) > 0.0]
    oscillatory = moving[moving.imag > 0.0]
    if oscillatory.size:
        return _pole_entry(oscillatory[np.argmin(-oscillatory.real / np.abs(oscillatory))])
    return _pole_entry(moving[np.argmax(moving.real)]) if moving.size else {}


def frequency_grid(sample_period: float) -> np.ndarray:
    """Log-spaced frequencies [Hz] from 1 mHz to just below the Nyquist frequency."""
    return np.geomspace(1e-3, 0.5 / sample_period * (1.0 - 1e-9), GRID_POINTS)


def response(system: ct.StateSpace, frequency_hz) -> np.ndarray:
    """Frequency response of a discrete SISO system at ``frequency_hz`` (complex)."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    return np.asarray(system(np.exp(2j * np.pi * f * system.dt)), dtype=complex).reshape(f.shape)


def margins(loop: ct.StateSpace) -> dict:
    """Gain and phase margins of a discrete SISO loop gain, from its frequency response.

    Phase crossovers are where the loop crosses the negative real axis (imaginary part
    changing sign with a negative real part), gain crossovers where ``|L| = 1``; each
    is refined by Brent's method. As in :func:`control.stability_margins`, the reported
    gain margin is the one closest to 1 (in log), the phase margin the one smallest in
    magnitude; all are listed. The Nyquist frequency, where a discrete loop is real,
    counts as a phase crossover when the loop is negative there.

    Returns
    -------
    dict
        ``gain_margin`` [-] and ``gain_margin_db``, ``phase_crossover_hz``,
        ``phase_margin_deg``, ``gain_crossover_hz``, and the lists ``gain_margins``,
        ``phase_crossovers_hz``, ``phase_margins_deg``, ``gain_crossovers_hz``.
        A margin is None where there is no crossover.
    """
    f = frequency_grid(loop.dt)
    values = response(loop, f)

    def value(x):
        return complex(response(loop, x)[0])

    phase_f = [brentq(lambda x: value(x).imag, f[k], f[k + 1], xtol=1e-12, rtol=1e-12)
               for k in np.flatnonzero(np.diff(np.sign(values.imag)) != 0)
               if values[k].real < 0.0 and values[k + 1].real < 0.0]
    nyquist = 0.5 / loop.dt
    at_nyquist = complex(np.asarray(loop(-1.0)).ravel()[0])
    if at_nyquist.real < 0.0:
        phase_f.append(nyquist)
    log_gain = np.log(np.abs(values))
    gain_f = [brentq(lambda x: math.log(abs(value(x))), f[k], f[k + 1], xtol=1e-12, rtol=1e-12)
              for k in np.flatnonzero(np.diff(np.sign(log_gain)) != 0)]
    phase_f, gain_f = _distinct(phase_f), _distinct(gain_f)
    gains = [1.0 / abs(at_nyquist if x == nyquist else value(x)) for x in phase_f]
    phases = [float(np.remainder(np.degrees(np.angle(value(x))), 360.0) - 180.0) for x in gain_f]
    out = {"gain_margin": None, "gain_margin_db": None, "phase_crossover_hz": None,
           "phase_margin_deg": None, "gain_crossover_hz": None, "gain_margins": gains,
           "phase_crossovers_hz": phase_f, "phase_margins_deg": phases,
           "gain_crossovers_hz": gain_f}
    if gains:
        k = int(np.argmin(np.abs(np.log(gains))))
        out.update(gain_margin=gains[k], gain_margin_db=20.0 * math.log10(gains[k]),
                   phase_crossover_hz=phase_f[k])
    if phases:
        k = int(np.argmin(np.abs(phases)))
        out.update(phase_margin_deg=phases[k], gain_crossover_hz=gain_f[k])
    return out


def _distinct(frequencies: list[float]) -> list[float]:
    """Crossings found twice (on a grid point, from both sides) counted once."""
    out: list[float] = []
    for f in sorted(frequencies):
        if not out or f - out[-1] > 1e-9 * f:
            out.append(f)
    return out


def bandwidth(closed: ct.StateSpace, drop_db: float = -3.0) -> float | None:
    """First frequency [Hz] where ``|T|`` falls ``drop_db`` below its low-frequency gain.

    ``T`` is a discrete SISO closed loop; its gain at the grid's lowest frequency
    (1 mHz) stands for the DC gain. None if the gain never falls that far below Nyquist.
    """
    f = frequency_grid(closed.dt)
    gain = np.abs(response(closed, f))
    level = gain[0] * 10.0 ** (drop_db / 20.0)
    below = np.flatnonzero(gain < level)
    if below.size == 0:
        return None
    k = int(below[0])
    return brentq(lambda x: abs(response(closed, x)[0]) - level, f[k - 1], f[k], xtol=1e-12,
                  rtol=1e-12)


def loop_sides(plant, valve_side: str):
    """The valve side of each command for a loop-command step of ``valve_side``.

    A 5/3 valve: that side. A pair of 3/3 valves driven mirrored: the flexor's valve
    moves with the loop command and the extensor's against it.
    """
    if plant.valve.layout != "3/3-pair":
        return valve_side
    opposite = {"mean": "mean", "positive": "negative", "negative": "positive"}
    if valve_side not in opposite:
        raise ValueError(f"valve_side must be 'mean', 'positive' or 'negative'; got "
                         f"{valve_side!r}")
    return (valve_side, opposite[valve_side])


def _model(scenario, point, key, coulomb, valve_side) -> LoopModel:
    valve_side = loop_sides(point.plant, valve_side)
    full = linearise(scenario, point.angle, mean_gauge_pressure=point.mean_gauge_pressure,
                     valve_side=valve_side, coulomb=coulomb, name="knee")
    plant = linearise(scenario, point.angle, mean_gauge_pressure=point.mean_gauge_pressure,
                      valve_side=valve_side, coulomb=coulomb, co_contraction=False, name="knee")
    pid = pid_system(scenario)
    ts = pid.dt
    sampled = ct.c2d(single_command(plant), ts, method="zoh")
    loop = -pid[INPUT, "theta"] * sampled["theta", INPUT]
    closed = closed_loop(plant, pid)
    closed_theta = closed["theta", "theta_ref"]
    s_closed = equivalent_s(closed.poles(), ts)
    lin = analysis.linearise(point.plant, point.state, valve_side=valve_side, coulomb=coulomb)
    frequency, damping = lin.mechanical_mode()
    stable = bool(np.all(np.abs(closed.poles()) < 1.0))
    report = {
        "description": REGIMES[key][1],
        "open_loop_poles": pole_table(np.linalg.eigvals(full.A)),
        "open_loop_note": "valve closed; the two poles at s = 0 are the air masses: the "
                          "integrator from valve command to angle, and the co-contraction",
        "mechanical_mode": {"frequency_hz": frequency, "damping_ratio": damping,
                            "note": "valve closed, air mass constant; a damping ratio above 1 "
                                    "is a pair of real poles"},
        "closed_loop_poles": pole_table(s_closed),
        "stable": stable,
        "least_damped_mode": least_damped(s_closed),
        "margins": margins(loop),
        "bandwidth_hz": bandwidth(closed_theta) if stable else None,
    }
    return LoopModel(key, plant, full, loop, closed, report)


def analyse_loop(scenario, angle: float | None = None, *, valve_side: str = "mean",
                 measure: bool = False) -> LoopAnalysis:
    """Poles, margins and bandwidth of a scenario's PID loop about a rest state.

    With ``measure``, the scenario is also run (as ``pamsim run`` runs it) and the
    document gets a ``"measured"`` entry: the verdict of
    :func:`pamsim.checks.diagnostics.oscillation` on that run, the one definition of
    oscillation ``run`` and ``compare`` report too, and a sentence on how it relates
    to the linear verdict (:func:`verdict_text`).

    Parameters
    ----------
    scenario : Scenario
        The plant and the PID (its gains, derivative filter and sample rate).
    angle : float or None
        Joint angle of the rest state [rad]; None for the scenario's start angle.
    valve_side : {"mean", "positive", "negative"}
        Slope of the valve at its closed centre (see :mod:`pamsim.studies.analysis`), for a step
        of the loop command (:func:`loop_sides` for a pair of 3/3 valves).
    measure : bool
        Also run the scenario and report the measured oscillation verdict.

    Returns
    -------
    LoopAnalysis

    Raises
    ------
    ValueError
        If there is no rest state at the angle, or the valve has a dead band.
    """
    point = operating_point(scenario, angle)
    models = {key: _model(scenario, point, key, coulomb, valve_side)
              for key, (coulomb, _) in REGIMES.items()}
    plant, controller = scenario.plant, scenario.controller
    joint = plant.joint
    state = point.state

    def friction(muscle):
        return {
            "viscous_Ns": muscle.viscous_friction_Ns,
            "coulomb_N": muscle.coulomb_friction_N,
            "rate_width_per_s": muscle.friction_rate_width_per_s,
            "coulomb_slope_at_rest_Ns": muscle.coulomb_friction_N
            / muscle.friction_rate_width_per_s,
            "rest_model_valid_below_deg_s": math.degrees(
                muscle.friction_rate_width_per_s * muscle.rest_length / joint.pulley_radius),
        }

    flexor, extensor = plant.muscles
    document = {
        "scenario": scenario.name,
        "operating_point": {
            "angle_deg": math.degrees(point.angle),
            "mean_gauge_pressure_bar": point.mean_gauge_pressure / BAR,
            "p_flexor_bar_abs": state[2] / BAR, "p_extensor_bar_abs": state[3] / BAR,
            "valve_command": 0.0,
            "payload_kg": joint.payload_kg,
            "external_torque_Nm": joint.external_torque_Nm,
        },
        "valve_layout": plant.valve.layout,
        "controller": {"kp_per_rad": controller.kp_per_rad,
                       "ki_per_rad_s": controller.ki_per_rad_s,
                       "kd_s_per_rad": controller.kd_s_per_rad,
                       "derivative_filter_hz": controller.derivative_filter_hz,
                       "derivative_setpoint_weight": controller.derivative_setpoint_weight,
                       "sample_rate_hz": controller.sample_rate_hz},
        "friction": (friction(flexor) if flexor == extensor
                     else {"flexor": friction(flexor), "extensor": friction(extensor)}),
        "valve_side": valve_side,
        "co_contraction_mode": "one closed-loop pole at s = 0 in every model: the mean "
                               "pressure of the two muscles, which the angle feedback does "
                               "not see (left out of the poles and margins below)",
        "conventions": "poles are continuous-time equivalents s = ln(z) / Ts [1/s]; margins of "
                       "the loop broken at the valve command (a pair of 3/3 valves driven "
                       "mirrored, command_extensor = -command_flexor, as the PID drives "
                       "it); bandwidth: -3 dB of theta / theta_ref; frequencies in Hz",
        "models": {key: model.report for key, model in models.items()},
    }
    if measure:
        document["measured"] = measured_oscillation(scenario)
        document["measured"]["verdict"] = verdict_text(document)
    return LoopAnalysis(document, models, models["rest"].loop.dt)


def measured_oscillation(scenario) -> dict:
    """Run ``scenario`` and return the measured oscillation verdict as a JSON entry.

    The run and the verdict are those of ``pamsim run`` (the scenario's reference over
    its duration; :func:`pamsim.checks.diagnostics.loop_health`), so the two commands give
    the same verdict on the same scenario.
    """
    from pamsim.checks.diagnostics import loop_health

    health = loop_health(scenario.run(), scenario.controller)
    return {**health.oscillation.as_dict(), "saturation_share": health.saturation_share,
            "description": health.oscillation.describe(),
            "run": f"the scenario's {scenario.reference.kind} reference over "
                   f"{scenario.simulation.duration_s:g} s, as pamsim run runs it"}


def verdict_text(document: dict) -> str:
    """How the linear verdict (the two friction models) and the measured one relate.

    The linear models say whether small deviations about the rest state grow; the
    measurement (:func:`pamsim.checks.diagnostics.oscillation`) whether the nonlinear loop,
    run on the scenario's reference, keeps a ripple. Where the linearised loop is
    unstable and the run settles into a limit cycle, both say the loop oscillates;
    the sentence says which case holds.
    """
    models = document["models"]
    measured = document["measured"]
    unstable = [key for key, report in models.items() if not report["stable"]]
    where = {("motion",): "in motion", ("rest",): "at rest",
             ("rest", "motion"): "at rest and in motion"}.get(tuple(unstable), "")
    worst = models["motion" if "motion" in unstable or not unstable else unstable[0]]
    mode = worst["least_damped_mode"]
    linear = ("no moving pole" if mode.get("frequency_hz") is None else
              f"{mode['frequency_hz']:.3g} Hz, damping ratio {mode['damping_ratio']:.2g}")
    if not measured.get("judged", True):
        return f"the run was too short to measure: {measured['description']}"
    if unstable and measured["oscillating"]:
        return (f"linearised {where}, the loop is unstable ({linear}); the nonlinear loop does "
                f"not diverge: the scenario's run settles into a limit cycle, "
                f"{measured['description']}. Both verdicts: the loop oscillates (lower kp or "
                "raise kd)")
    if unstable:
        return (f"linearised {where}, the loop is unstable ({linear}), but the scenario's run "
                f"does not oscillate ({measured['description']}): the knee rests long enough "
                "for the stable rest model to apply, or the nonlinear loop damps the small "
                "ripple")
    if measured["oscillating"]:
        return (f"linearised, the loop is stable in both models (least damped in motion: "
                f"{linear}), but the scenario's run oscillates: {measured['description']} (a "
                "lightly damped mode that the reference keeps exciting, or a limit cycle "
                "through the valve's saturation, which the linear models do not see)")
    return (f"linearised, the loop is stable in both models, and the scenario's run does not "
            f"oscillate ({measured['description']})")


def summary_lines(analysis: LoopAnalysis) -> list[str]:
    """The lines ``pamsim analyse`` prints."""
    doc = analysis.document
    c = doc["controller"]
    lines = [f"{doc['scenario']}: rest at {doc['operating_point']['angle_deg']:.4g} deg; PID at "
             f"{c['sample_rate_hz']:g} Hz (kp {c['kp_per_rad']:g} /rad, ki {c['ki_per_rad_s']:g} "
             f"/(rad s), kd {c['kd_s_per_rad']:g} s/rad, filter {c['derivative_filter_hz']:g} Hz)"]
    for key, model in analysis.models.items():
        r = model.report
        mode, m = r["least_damped_mode"], r["margins"]
        least = "no moving pole" if mode.get("frequency_hz") is None else (
            f"least damped {mode['frequency_hz']:.3g} Hz, damping ratio "
            f"{mode['damping_ratio']:.3g}")
        gm = "none" if m["gain_margin"] is None else (
            f"{m['gain_margin']:.3g} ({m['gain_margin_db']:.3g} dB) at "
            f"{m['phase_crossover_hz']:.3g} Hz")
        pm = "none" if m["phase_margin_deg"] is None else (
            f"{m['phase_margin_deg']:.3g} deg at {m['gain_crossover_hz']:.3g} Hz")
        bw = "-" if r["bandwidth_hz"] is None else f"{r['bandwidth_hz']:.3g} Hz"
        verdict = "stable" if r["stable"] else "UNSTABLE"
        lines.append(f"  {key:<6} {verdict}; {least}; gain margin {gm}; phase margin {pm}; "
                     f"bandwidth {bw}")
    motion = analysis.models["motion"].report
    mode = motion["least_damped_mode"]
    if "measured" in doc:
        lines.append(f"  measured on a run: {doc['measured']['verdict']}")
    elif not motion["stable"] and mode.get("frequency_hz") is not None:
        lines.append(f"  in motion the linear loop is unstable at {mode['frequency_hz']:.3g} Hz: "
                     "expect a ripple near that frequency in the valve command while tracking "
                     "(lower kp or raise kd)")
    return lines


def _hz_axis(ax):
    ax.set_xscale("log")
    ax.grid(True, which="both", lw=0.3)


def bode_figure(analysis: LoopAnalysis):
    """Loop gain (magnitude, phase) and closed-loop magnitude against frequency [Hz]."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 8.0), layout="constrained")
    ax = fig.subplots(3, 1, sharex=True)
    f = frequency_grid(analysis.sample_period)
    for k, (key, model) in enumerate(analysis.models.items()):
        color = f"C{k}"
        loop = response(model.loop, f)
        ax[0].plot(f, 20 * np.log10(np.abs(loop)), color, lw=1.2, label=key)
        ax[1].plot(f, np.degrees(np.unwrap(np.angle(loop))), color, lw=1.2, label=key)
        closed = response(model.closed["theta", "theta_ref"], f)
        ax[2].plot(f, 20 * np.log10(np.abs(closed)), color, lw=1.2, label=key)
        m = model.report["margins"]
        if m["gain_crossover_hz"] is not None:
            ax[0].axvline(m["gain_crossover_hz"], color=color, lw=0.6, ls="--")
        if m["phase_crossover_hz"] is not None:
            ax[1].axvline(m["phase_crossover_hz"], color=color, lw=0.6, ls=":")
        if model.report["bandwidth_hz"] is not None:
            ax[2].axvline(model.report["bandwidth_hz"], color=color, lw=0.6, ls="--")
    ax[0].axhline(0.0, color="0.3", lw=0.6)
    ax[1].axhline(-180.0, color="0.3", lw=0.6)
    ax[2].axhline(-3.0, color="0.3", lw=0.6)
    ax[0].set_ylabel("loop gain |L| [dB]")
    ax[1].set_ylabel("loop phase [deg]")
    ax[2].set_ylabel("closed loop |theta / theta_ref| [dB]")
    ax[2].set_xlabel("frequency [Hz]")
    ax[2].set_ylim(-60.0, 20.0)
    for a in ax:
        _hz_axis(a)
        a.legend(loc="lower left", fontsize=8)
    ax[0].set_title(f"{analysis.document['scenario']}: loop broken at the valve command "
                    "(dashed: gain crossover, dotted: phase crossover)", fontsize=10)
    return fig


def pole_figure(analysis: LoopAnalysis):
    """Open-loop (x) and closed-loop (o) poles: s-plane equivalents and the z-plane."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.8), layout="constrained")
    ax_s, ax_z = fig.subplots(1, 2)
    ts = analysis.sample_period
    for k, (key, model) in enumerate(analysis.models.items()):
        color = f"C{k}"
        s_open = np.linalg.eigvals(model.plant.A)
        s_closed = equivalent_s(model.closed.poles(), ts)
        ax_s.plot(s_open.real, s_open.imag / (2 * np.pi), "x", color=color, ms=8,
                  label=f"{key}: open loop")
        ax_s.plot(s_closed.real, s_closed.imag / (2 * np.pi), "o", color=color, mfc="none",
                  ms=8, label=f"{key}: closed loop")
        z_open = np.exp(s_open * ts)
        z_closed = model.closed.poles()
        ax_z.plot(z_open.real, z_open.imag, "x", color=color, ms=8, label=f"{key}: open loop")
        ax_z.plot(z_closed.real, z_closed.imag, "o", color=color, mfc="none", ms=8,
                  label=f"{key}: closed loop")
    ax_s.set_xscale("symlog", linthresh=1.0)
    ax_s.axvline(0.0, color="0.3", lw=0.6)
    ax_s.set_xlabel("Re s [1/s]")
    ax_s.set_ylabel("Im s / 2 pi [Hz]")
    ax_s.set_title("continuous-time equivalents s = ln(z) / Ts", fontsize=10)
    ax_s.grid(True, lw=0.3)
    ax_s.legend(fontsize=8)
    circle = np.exp(1j * np.linspace(-0.2, 0.2, 400))
    ax_z.plot(circle.real, circle.imag, color="0.3", lw=0.8, label="unit circle")
    ax_z.set_xlim(0.88, 1.02)
    ax_z.set_ylim(-0.1, 0.1)
    ax_z.set_aspect("equal")
    ax_z.set_xlabel("Re z")
    ax_z.set_ylabel("Im z")
    ax_z.set_title(f"z-plane near z = 1, Ts = {ts * 1e3:g} ms (every pole: analysis.json)",
                   fontsize=10)
    ax_z.legend(fontsize=8, loc="lower left")
    ax_z.grid(True, lw=0.3)
    return fig


def png_bytes(fig, dpi: int = 130) -> bytes:
    """A figure rendered to PNG in memory."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
