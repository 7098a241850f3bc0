"""Parameter sweeps: grid, random and Monte Carlo runs of a scenario, resumable, local or on Dask.

A sweep file (TOML) names a scenario, a kind of sweep and the parameters it varies::

    name = "valve-x-friction"
    scenario = "knee_sine.toml"      # relative to this file; or an inline [scenario] table
    kind = "grid"                    # grid | random | monte-carlo

    [[parameters]]
    name = "plant.valve.max_area_mm2"        # dotted path of a scenario field
    values = [20.0, 41.5, 80.0]              # grid: these values ...
    [[parameters]]
    name = "plant.muscle.viscous_friction_Ns"
    low = 100.0                              # ... or low, high and count (scale = "log" for
    high = 600.0                             #     geometric spacing)
    count = 6

Keys of the sweep file (every other key is an error that names it):

``name``, ``description``
    Free text; the name defaults to the file's stem.
``scenario``
    A scenario file name, relative to the sweep file, or an inline ``[scenario]`` table
    (the format of :mod:`pamsim.scenarios`, omitted keys take their defaults), or a plant
    scenario (:mod:`pamsim.scenarios.plant`: a plant of your own), whose metric columns
    carry its coordinates' unit (``rmse_mm``, ``max_abs_error_mm``) and whose
    ``air_use_NL`` and ``oscillating`` cells, measures of the knee's model, stay empty.
``kind``
    ``"grid"``: every combination of the parameters' values, the last parameter varying
    fastest. ``"random"``: ``samples`` runs, each parameter drawn independently, uniformly in
    ``[low, high)`` (log-uniformly with ``scale = "log"``), or uniformly among ``values``.
    ``"monte-carlo"``: ``samples`` runs, each parameter perturbed about the scenario's own
    value by ``relative``: uniform in ``value * (1 +- relative)`` (the default) or, with
    ``distribution = "normal"``, normal with standard deviation ``relative * value``.
``samples``, ``seed``
    Number of runs and the seed (default 0) of ``random`` and ``monte-carlo`` sweeps;
    not allowed for a grid.
``[[parameters]]``
    ``name`` is a dotted path into the scenario: ``plant.valve.max_area_mm2``,
    ``controller.kp_per_rad``, ``reference.period_s``, ``simulation.method``, ... An unknown
    path is an error listing the fields there. Then, by kind: ``values`` or ``low``, ``high``
    and ``count`` (grid); ``low`` and ``high`` or ``values`` (random); ``relative`` and
    optionally ``distribution`` (monte-carlo). ``scale = "linear" | "log"`` applies to
    ``low``/``high``. Only number fields take ``low``/``high``/``relative``; ``values`` may be
    strings too (e.g. ``simulation.method``).
``[monte_carlo]``
    Shortcut of a monte-carlo sweep: ``all_plant_parameters = true`` with ``relative`` (and
    optionally ``distribution``, ``exclude = [names]``) perturbs every number field under
    ``plant`` that the scenario gives a non-zero value (fields left empty, such as a derived
    inertia, are not perturbed unless set in the scenario). ``[[parameters]]`` entries come
    first and take precedence over the shortcut for their names.

Values and bounds. Every value a sweep can produce is checked against its field's type and
range before anything runs: a grid value or a ``low``/``high`` outside the field's range is an
error naming the field, its unit and range. Monte Carlo draws are *clipped* to the field's
range (a lower bound of 1.0 for ``polytropic_index`` keeps half its draws at 1.0, for
instance); ``sweep.json`` records for every parameter its nominal value, bounds and how many
draws were clipped. Constraints between fields (supply above atmosphere, high above low,
initial contraction below the slack contraction, a start that the muscles can hold, a
control period that is a whole number of steps) can only be checked per run: such a run is
recorded in the results as failed with ``message = "invalid scenario: ..."`` (or ``"cannot
run: ..."``), and the sweep goes on.

Runs are numbered ``0..N-1`` and are a pure function of the sweep's definition: each random
parameter draws from its own stream seeded by ``(seed, name)``, so the same file and seed
give the same runs, and run ``i``'s value of a parameter depends only on the seed, its name,
its distribution and ``i`` (raising ``samples`` keeps the first runs).

Output folder, :func:`run_sweep`:

``sweep.json``
    The resolved definition (with the base scenario written out), its hash and a hash of
    the generated run table, pamsim's and numpy's versions; written atomically once.
``results.csv``
    One row per run, appended chunk by chunk as chunks complete (so in completion order,
    not run order): ``run``, one column per parameter (named by its path), ``rmse_deg``,
    ``mae_deg``, ``nrmse_pct`` (as in :mod:`pamsim.metrics`), ``air_use_NL`` (the air
    drawn from the supply [normal litres, ISO 8778]) and ``valve_saturation_pct`` (the
    share of control instants with a valve command at its limit [%]), both as ``pamsim
    compare`` counts them, and ``oscillating`` (True/False: a sustained ripple of the angle
    that the reference does not ask for, :func:`pamsim.checks.diagnostics.oscillation`, the
    verdict ``pamsim run`` reports; empty when the run is too short to judge: its second
    half under 0.5 s); these are empty for a failed run; then ``failed`` (True/False) and
    ``message`` (empty unless failed).
    After every chunk the file is flushed and fsync'ed: an interruption loses at most the
    chunks in flight. A chunk keeps its runs' trajectories until their row is computed
    (80 bytes per run and control instant; a chunk over 2 million instants runs in parts).
``summary.json``, ``nrmse.png``
    Counts (of runs, failed, invalid and oscillating runs), the best run by NRMSE, the 5th, 50th and 95th percentiles of NRMSE, and a
    figure of NRMSE against the swept parameter(s) (one parameter: a curve; two: a map;
    more: a histogram with those percentiles), once the sweep is complete.
``.pamsim-sweep.lock``
    Held (``flock``) while a sweep runs into the folder: a second sweep into the same
    folder is refused with a message until the first ends (or its process dies).

Resuming: rerunning the same sweep into the same folder reads ``results.csv``, drops an
incomplete last line (the trace of an interrupted append), and runs only the runs missing
from it. A folder whose ``sweep.json`` holds a different definition is refused with the
fields that differ.

Progress (``progress=True``, ``pamsim sweep`` without ``--quiet``) goes to stderr: a bar
on a terminal, else (a log file, ``nohup``, CI) plain lines, one per tenth of the sweep and
one at least every 30 s, with the runs done of the total, the failures and an estimate
of the time left.

Examples: ``examples/sweeps/sweep_valve_friction.toml`` (a grid over valve area and viscous
friction) and ``examples/sweeps/sweep_uncertainty.toml`` (Monte Carlo, +-10 % on the plant).

Execution: runs are grouped by what :func:`pamsim.run.batch.simulate_batch` needs them to share
(duration, time step, method, pressure margin, controller rate) and run in chunks
(``chunk_size``, 64 by default) in-process, or, given a Dask scheduler address, as tasks on a
``dask.distributed`` cluster whose workers have pamsim installed (and can read any reference
files at the same paths). Each chunk runs the compiled batch kernel over all the cores of its
worker, so run one single-threaded worker per machine.
"""
from pamsim.plots.sweep import plot_sweep
from pamsim.studies.sweep.run import (
                                       CANNOT_RUN_PREFIX,
                                       DEFAULT_CHUNK_SIZE,
                                       INVALID_PREFIX,
                                       Chunk,
                                       run_chunk,
                                       run_sweep,
)

# private helpers that other modules import from here
from pamsim.studies.sweep.spec import (
                                       KINDS,
                                       MAX_RUNS,
                                       MAX_VALUES,
                                       SWEEP_FORMAT,
                                       MonteCarloSpec,
                                       ParameterSpec,
                                       Sweep,
                                       SweepConfigError,
                                       SweepSpec,
                                       SweptParameter,
                                       _resolve,
                                       load_sweep,
                                       parse_sweep,
)
from pamsim.studies.sweep.store import (
                                       FIGURE_FILE,
                                       LOCK_FILE,
                                       RESULTS_FILE,
                                       SPEC_FILE,
                                       SUMMARY_FILE,
                                       TAIL_COLUMNS,
                                       _lock_folder,
                                       _unlock,
                                       completed_runs,
)
from pamsim.studies.sweep.summary import PERCENTILES, SweepSummary

__all__ = ["Chunk", "ParameterSpec", "MonteCarloSpec", "Sweep", "SweepConfigError", "SweepSpec",
           "SweepSummary", "SweptParameter", "completed_runs", "load_sweep", "parse_sweep",
           "plot_sweep", "run_chunk", "run_sweep"]
