"""Write the synthetic example records of ``examples/data/`` (made by pamsim, not measured).

They let the README's fitting and validation commands run as written:

- ``rig_30kg_4bar_synthetic.csv``: the single-muscle rig of the paper's Section III
  (30 kg at 4 bar gauge, ``examples/rig/rig_30kg_4bar.toml``) simulated with known
  "true" values (Cv = 500 N s, C = 0.7, k = 1.2) and measurement noise: length
  (0.2 mm) and pressure (0.02 bar);
- ``knee_multisine_synthetic.csv``: the knee in open loop under a multisine valve
  command (Cv = 400 N s, Cc = 15 N, C = 0.7), angle (0.05 deg) and both pressures
  (0.01 bar), for ``pamsim fit-dynamic``;
- ``knee_steps_synthetic.csv``: the same knee under valve steps, a record the fit has
  not seen, for ``pamsim replay``.

Each file starts with comment lines saying it is synthetic and how it was made. The
noise is seeded: running this script again writes the same files::

    python scripts/make_example_records.py [--out examples/data]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BAR = 1.0e5

RIG_TRUTH = {"viscous_friction_Ns": 500.0, "discharge_coefficient": 0.7, "correction_k": 1.2}
KNEE_TRUTH = {"viscous_friction_Ns": 400.0, "coulomb_friction_N": 15.0,
              "discharge_coefficient": 0.7}


def multisine(t: np.ndarray, rest: float = 0.3, amplitude: float = 0.3) -> np.ndarray:
    """Valve command: closed for ``rest`` s, then five sines summed, clipped to +-amplitude."""
    frequencies, phases = (0.7, 1.9, 3.7, 6.1, 9.3), (0.0, 1.0, 2.3, 4.1, 5.5)
    tau = np.clip(t - rest, 0.0, None)
    u = sum(0.1 * np.sin(2 * np.pi * f * tau + ph) for f, ph in zip(frequencies, phases))
    u = np.clip(u - u[0], -amplitude, amplitude)
    u[t < rest] = 0.0
    return u


def steps(t: np.ndarray, rest: float = 0.3) -> np.ndarray:
    """Valve command: closed for ``rest`` s, then held steps of +-0.15 and +-0.25."""
    levels = np.array([0.15, -0.25, 0.25, -0.15, 0.1, -0.1])
    index = np.clip(((t - rest) // 0.5).astype(int), 0, levels.size - 1)
    u = levels[index]
    u[t < rest] = 0.0
    return u


def write(path: Path, header: list[str], columns: dict[str, np.ndarray]) -> None:
    names = list(columns)
    table = np.column_stack([columns[n] for n in names])
    lines = [f"# {line}" for line in header] + [",".join(names)]
    lines += [",".join(f"{v:.9g}" for v in row) for row in table]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv=None) -> int:
    from pamsim.params import KneeParams
    from pamsim.run.open_loop import simulate_open_loop
    from pamsim.run.rig import simulate_rig
    from pamsim.scenarios.rig import load_rig_scenario

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "examples" / "data")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    made = "SYNTHETIC record made by pamsim (scripts/make_example_records.py), not measured"

    rig = load_rig_scenario(ROOT / "examples" / "rig" / "rig_30kg_4bar.toml").rig
    truth = rig.model_copy(update={
        "muscle": rig.muscle.model_copy(update={k: RIG_TRUTH[k] for k in
                                                ("viscous_friction_Ns", "correction_k")}),
        "valve": rig.valve.model_copy(update={"discharge_coefficient":
                                              RIG_TRUTH["discharge_coefficient"]})})
    t = np.arange(801) * 1e-3
    clean = simulate_rig(truth, times=t)
    rng = np.random.default_rng(7)
    write(args.out / "rig_30kg_4bar_synthetic.csv", [
        made + ".",
        "Rig of examples/rig/rig_30kg_4bar.toml with Cv = 500 N s, C = 0.7, k = 1.2;",
        "noise: length 0.2 mm, pressure 0.02 bar (standard deviations), seed 7."],
        {"time_s": t, "length_m": clean.length + rng.normal(0.0, 0.2e-3, t.size),
         "pressure_bar_abs": clean.pressure / BAR + rng.normal(0.0, 0.02, t.size)})

    knee = KneeParams(muscle={k: KNEE_TRUTH[k] for k in ("viscous_friction_Ns",
                                                          "coulomb_friction_N")},
                      valve={"discharge_coefficient": KNEE_TRUTH["discharge_coefficient"]})
    mean = 0.5 * (knee.pneumatics.supply_pressure - knee.pneumatics.atmospheric_pressure)
    for name, command, seed, what in (
            ("knee_multisine_synthetic.csv", multisine, 11, "a multisine valve command"),
            ("knee_steps_synthetic.csv", steps, 12, "valve steps")):
        t = np.arange(3001) * 1e-3
        u = command(t)
        run = simulate_open_loop(knee, t, u, start_angle=0.0, mean_gauge_pressure=mean)
        rng = np.random.default_rng(seed)
        write(args.out / name, [
            made + ".",
            f"Default knee in open loop under {what}, with Cv = 400 N s, Cc = 15 N, C = 0.7;",
            f"noise: angle 0.05 deg, pressures 0.01 bar (standard deviations), seed {seed}."],
            {"time_s": t, "command": u,
             "angle_deg": np.degrees(run["theta"]) + rng.normal(0.0, 0.05, t.size),
             "p_flexor_bar_abs": run["p_flexor"] / BAR + rng.normal(0.0, 0.01, t.size),
             "p_extensor_bar_abs": run["p_extensor"] / BAR + rng.normal(0.0, 0.01, t.size)})
    print(f"wrote {args.out}/rig_30kg_4bar_synthetic.csv, knee_multisine_synthetic.csv, "
          "knee_steps_synthetic.csv")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
