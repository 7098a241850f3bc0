"""The ``pamsim sweep`` subcommand: a thin layer over :mod:`pamsim.studies.sweep`.

``pamsim sweep SWEEP.toml --out DIR [--scheduler ADDRESS] [--chunk-size N] [--max-runs N]
[--threads N] [--quiet] [--dry-run]`` runs the runs of the sweep missing from ``DIR``
(all of them the first time), appending to ``DIR/results.csv``, then prints one summary
line and writes ``DIR/summary.json``. Progress goes to stderr: a bar on a terminal, plain
lines otherwise (a log, ``nohup``, CI), none with ``--quiet``. Rerunning the same command after an interruption
resumes it. An invalid sweep file, a folder of another sweep or a bad option exits with
status 2 and one message (:func:`pamsim.cli.main` turns :class:`ValueError` and
:class:`~pamsim.scenarios.ConfigError` into it); an interruption exits with 130.

This module imports nothing heavy at import time: :func:`pamsim.cli.build_parser` calls
:func:`add_sweep_parser` for every command.
"""
from __future__ import annotations

import sys

EXIT_INPUT, EXIT_INTERRUPTED = 2, 130


def add_sweep_parser(subparsers) -> None:
    """Register the ``sweep`` subcommand on ``subparsers`` (from ``add_subparsers``)."""
    parser = subparsers.add_parser(
        "sweep", help="run a grid, random or Monte Carlo sweep over scenario parameters",
        description="Run every run of a sweep file (grid, random or monte-carlo over scenario "
                    "parameters; format in pamsim.studies.sweep) missing from the output folder, "
                    "appending their metrics to DIR/results.csv as chunks complete. Rerun the "
                    "same command to resume an interrupted sweep.")
    parser.add_argument("sweep", metavar="SWEEP.toml", help="sweep file (TOML)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run the chunks on the dask.distributed cluster of this scheduler, "
                             "e.g. tcp://10.0.0.5:8786 (needs dask.distributed: from a clone, "
                             "pip install -e '.[dask]'; default: in this process)")
    parser.add_argument("--chunk-size", type=int, default=64, metavar="N",
                        help="runs per batch and per append to results.csv (64)")
    parser.add_argument("--max-runs", type=int, default=None, metavar="N",
                        help="run at most N of the missing runs, then stop (rerun to continue)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="threads of the batch kernel (default: all cores)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress: a bar on a terminal, else a line per tenth of the "
                             "sweep (and at least every 30 s) on stderr")
    parser.add_argument("--dry-run", action="store_true",
                        help="validate the sweep, print its runs and parameters, run nothing")
    parser.set_defaults(func=run_sweep_command)


def run_sweep_command(args) -> int:
    """Run ``pamsim sweep`` with parsed ``args``; return the exit status."""
    from pamsim.studies.sweep import completed_runs, load_sweep, run_sweep

    for option in ("chunk_size", "threads"):
        value = getattr(args, option)
        if value is not None and value < 1:
            raise ValueError(f"--{option.replace('_', '-')} must be at least 1; got {value}")
    if args.max_runs is not None and args.max_runs < 0:
        raise ValueError(f"--max-runs must be at least 0; got {args.max_runs}")
    sweep = load_sweep(args.sweep)
    if args.dry_run:
        print(f"{args.sweep}: valid {sweep.kind} sweep {sweep.name!r}, {sweep.n_runs} runs over "
              f"{len(sweep.parameters)} parameter(s)")
        for p in sweep.parameters:
            column = sweep.columns[p.name]
            span = (f"{column.min():.6g} .. {column.max():.6g}" if column.dtype.kind == "f"
                    else ", ".join(sorted({str(v) for v in column})))
            print(f"  {p.name}: {p.how}; values {span}"
                  + (f"; {p.clipped} draws clipped to the field's range" if p.clipped else ""))
        return 0
    try:
        summary = run_sweep(sweep, args.out, scheduler=args.scheduler,
                            chunk_size=args.chunk_size, max_runs=args.max_runs,
                            threads=args.threads, progress=not args.quiet)
    except ImportError as error:
        print(f"pamsim: {error}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        saved = completed_runs(sweep, args.out)
        print(f"pamsim: interrupted; {saved} of {sweep.n_runs} runs are saved in "
              f"{args.out}/results.csv: rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(summary.line())
    return 0
