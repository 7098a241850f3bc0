"""The knee under its PID as plain C, built and timed beside pamsim's engine.

:func:`time_c` compiles ``c/knee_pid.c`` (shipped with pamsim) with the system's C compiler
(``$CC``, else ``cc`` or ``gcc``: ``-O3 -march=native``, one thread), hands it the packed
model of a knee scenario, the PID's gains and state, the start state, the reference rows and
a Runge-Kutta tableau, runs it, and returns its best time over a few runs and the angles it
computed, which must agree with pamsim's compiled run of the same scenario (the same model,
controller and integration; they differ by the order in which the compilers round). Without
a C compiler it says so and returns None. ``pamsim bench`` prints the ratios.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from pamsim.plants import knee

#: The model's constants the C program reads, in its struct's order.
MODEL_FIELDS = (
    "PULLEY_RADIUS", "SHANK_MASS", "SHANK_LENGTH", "INERTIA", "PAYLOAD", "EXTERNAL_TORQUE",
    "GRAVITY", "EPS0", "FLEXOR+REST_LENGTH", "EXTENSOR+REST_LENGTH", "FLEXOR+REST_AREA",
    "FLEXOR+TL_A", "FLEXOR+TL_B", "FLEXOR+CORRECTION_K", "EXTENSOR+REST_AREA", "EXTENSOR+TL_A",
    "EXTENSOR+TL_B", "EXTENSOR+CORRECTION_K", "FLEXOR+VISCOUS", "FLEXOR+COULOMB",
    "FLEXOR+RATE_WIDTH", "EXTENSOR+VISCOUS", "EXTENSOR+COULOMB", "EXTENSOR+RATE_WIDTH",
    "SAME_FRICTION", "FLEXOR+VOLUME_SCALE", "FLEXOR+COS2", "EXTENSOR+VOLUME_SCALE",
    "EXTENSOR+COS2", "TUBE_VOLUME", "GAS_CONSTANT", "TEMPERATURE", "POLYTROPIC", "P_SUPPLY",
    "P_ATM", "MAX_AREA", "FLOW_GAIN", "GAMMA", "LAMINAR_RATIO", "R_CRIT", "PSI_CHOKED",
    "PSI_LAMINAR", "PRESSURE_LIMIT")
FLAGS = ("-O3", "-march=native")


@dataclass(frozen=True)
class CTiming:
    """The C program's best time of one run [s], its angles at the control instants [rad],
    and the compiler and flags it was built with."""

    seconds: float
    theta: np.ndarray
    compiler: str


def compiler() -> str | None:
    """The C compiler to build with (``$CC``, else ``cc`` or ``gcc`` on the path), or None."""
    named = os.environ.get("CC")
    if named:
        return shutil.which(named)
    return shutil.which("cc") or shutil.which("gcc")


def model_constants(p: np.ndarray) -> np.ndarray:
    """The packed knee ``p``'s constants in :data:`MODEL_FIELDS` order."""
    values = []
    for name in MODEL_FIELDS:
        base, _, slot = name.partition("+")
        index = getattr(knee, base) + (getattr(knee, slot) if slot else 0)
        values.append(p[index])
    return np.array(values, dtype=np.float64)


def supported(run) -> str | None:
    """Why the C program cannot run a prepared knee run, or None (it is written for the
    paper's configuration: a 5/3 ideal valve, the orifice law, Tondu-Lopez muscles, the
    PID, no disturbance)."""
    p = run.p
    if run.controller != "pid":
        return "the C program runs the PID only"
    if (p[knee.VALVE_LAYOUT] != knee.FIVE_THREE or p[knee.VALVE_TIME_CONSTANT] > 0.0
            or p[knee.DEAD_BAND] > 0.0 or p[knee.FLOW_LAW] != knee.ORIFICE_LAW):
        return "the C program models an ideal 5/3 valve with the orifice law"
    from pamsim.plants.muscle import tondu_lopez_only

    if not tondu_lopez_only(p, (knee.FLEXOR, knee.EXTENSOR)):
        return "the C program models Tondu-Lopez muscles"
    if run.schedule_slots.size or run.noise.shape[0] or run.delay or np.any(run.quantum > 0.0):
        return "the C program runs without disturbances"
    if len(set(run.steps.tolist())) != 1:
        return "the C program takes one number of steps per control period"
    return None


def time_c(run, tableau, repeats: int = 5, workdir: str | Path | None = None) -> CTiming | None:
    """Build the C program and run the prepared knee ``run`` (from
    :func:`pamsim.run.simulation.prepare_closed_loop`) with ``tableau``; None without a C
    compiler.

    Raises
    ------
    ValueError
        If the run is not one the C program models (:func:`supported`), or it fails to
        build or to run (its message).
    """
    cc = compiler()
    if cc is None:
        return None
    problem = supported(run)
    if problem is not None:
        raise ValueError(problem)
    source = resources.files("pamsim.studies").joinpath("c/knee_pid.c").read_text(
        encoding="utf-8")
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        folder = Path(tmp)
        (folder / "knee_pid.c").write_text(source, encoding="utf-8")
        binary = folder / "knee_pid"
        built = subprocess.run([cc, *FLAGS, "-o", str(binary), str(folder / "knee_pid.c"),
                                "-lm"], capture_output=True, text=True)
        if built.returncode != 0:
            raise ValueError(f"{cc} could not build the C benchmark: {built.stderr[-500:]}")
        m = run.times.size - 1
        a = np.asarray(tableau.a, dtype=np.float64)
        header = [len(MODEL_FIELDS), a.shape[0], m, int(run.steps[0]), float(run.dts[0]),
                  run.pressure_margin]
        payload = np.concatenate([
            np.array(header, dtype=np.float64), model_constants(run.p), a.ravel(),
            np.asarray(tableau.b, dtype=np.float64), run.gains[:8], run.controller_state[:3],
            run.x0, np.ascontiguousarray(run.reference[:, :3]).ravel()])
        payload.astype("<f8").tofile(folder / "input.bin")
        ran = subprocess.run([str(binary), str(folder / "input.bin"), str(folder / "out.bin"),
                              str(int(repeats))], capture_output=True, text=True)
        if ran.returncode not in (0, 3):
            raise ValueError(f"the C benchmark failed: {ran.stderr[-500:]}")
        out = np.fromfile(folder / "out.bin", dtype="<f8")
    if ran.returncode == 3:
        raise ValueError("the C benchmark's run failed (a state out of range)")
    return CTiming(float(out[-1]), out[:-1], f"{Path(cc).name} {' '.join(FLAGS)}")


__all__ = ["CTiming", "compiler", "model_constants", "supported", "time_c"]
