"""Write two synthetic single-muscle records to practise on (examples/data/rig_dmsp10_vppm_*.csv).

A Festo DMSP-10-250 (its static law fitted to its measured force map, Martens &
Boblan 2017) on a VPPM-class pressure regulator lifts 2 kg with a preload and a
spring; the set point steps at random every second or so for 6 s; stroke and gauge
pressure are logged at 100 Hz with noise, in a logger's units (see
docs/dynamic_fitting.md). ``rig_dmsp10_vppm_synthetic.csv`` is the one to fit,
``rig_dmsp10_vppm_validation_synthetic.csv`` another run of the same rig (other steps,
other noise) to validate the fit on. The truth is
:func:`pamsim.identify.synthetic.dmsp10_vppm_rig`.

    python examples/rig/make_synthetic_record.py
"""
from pathlib import Path

from pamsim.identify.synthetic import (
    dmsp10_vppm_rig,
    step_commands,
    synthetic_rig_record,
    write_record,
)

COMMENT = ("SYNTHETIC record made by pamsim (examples/rig/make_synthetic_record.py), not "
           "measured.\nDMSP-10-250 on a VPPM-class regulator (pamsim.identify.synthetic."
           "dmsp10_vppm_rig): preload 15 N,\nspring 1.5 N/mm, dead time 80 ms, lags 50/90 ms, "
           "dead zone 0.3 V, slip 6 N, creep 0.003/bar over 1.5 s;\nnoise: stroke 0.05 mm, "
           "pressure 0.01 bar (standard deviations), seeds {steps} (steps) and {noise}.")
data = Path(__file__).resolve().parents[1] / "data"
for name, steps, noise in (("synthetic", 3, 1), ("validation_synthetic", 5, 2)):
    times, commands = step_commands(6.0, seed=steps)
    record = synthetic_rig_record(dmsp10_vppm_rig(), times, commands, seed=noise)
    print(write_record(data / f"rig_dmsp10_vppm_{name}.csv", record,
                       COMMENT.format(steps=steps, noise=noise)))

# A third record carrying every feature a real record of this kind shows (read it with
# examples/rig/columns_features.toml): a slew-rate-limited regulator, a longer dead time
# from empty, a set-point band that drifts back, a load that levels off with stroke, and a
# pressure transducer that reads 0.29 bar low and clips at 0.
FEATURES = dict(saturating_force_N=40.0, saturation_stroke_mm=4.0,
                regulator={"rise_rate_bar_s": 6.0, "fall_rate_bar_s": 4.0,
                           "empty_dead_time_s": 0.1, "hysteresis_bar": 0.06,
                           "drift_time_s": 3.0})
times, commands = step_commands(6.0, seed=7)
record = synthetic_rig_record(dmsp10_vppm_rig(**FEATURES), times, commands, seed=3,
                              pressure_offset_bar=-0.29, pressure_clipped_at_bar=0.0)
print(write_record(data / "rig_dmsp10_vppm_features_synthetic.csv", record, (
    "SYNTHETIC record made by pamsim (examples/rig/make_synthetic_record.py), not measured.\n"
    "The DMSP-10-250 on a VPPM-class regulator of rig_dmsp10_vppm_synthetic.csv, with: rise\n"
    "and fall rates 6 and 4 bar/s, 100 ms more dead time from empty (over 0.5 bar), a set-point\n"
    "band of 0.06 bar drifting back in 3 s, a load levelling off at 40 N more over 4 mm; the\n"
    "pressure reads 0.29 bar low and clips at 0. Seeds 7 (steps) and 3 (noise).")))
