"""``pamsim export-fmu SCENARIO --out knee.fmu``: the command-line side of :mod:`pamsim.interop.fmu`."""
from __future__ import annotations

from pathlib import Path


def _cmd_export_fmu(args) -> int:
    try:
        from pamsim.interop.fmu import export_fmu
    except ImportError as error:
        raise ValueError(f"export-fmu needs pythonfmu ({error}): install pamsim with its fmi "
                         f"extra, pip install -e '.[fmi]' from a clone") from None
    from pamsim.io import check_out_folder
    from pamsim.scenarios import load_scenario

    out = Path(args.fmu)
    if out.is_dir():
        raise ValueError(f"--out {args.fmu}: is a folder; name the .fmu file to write, e.g. "
                         f"{out / 'knee.fmu'}")
    check_out_folder(str(out.parent))
    scenario = load_scenario(args.scenario)
    path = export_fmu(scenario, out)
    kind = "3/3 valve pair" if scenario.plant.valve.layout == "3/3-pair" else "5/3 valve"
    print(f"{scenario.name}: FMI 2.0 co-simulation FMU of the knee ({kind}) -> {path}; "
          f"it runs pamsim, so the host needs a Python with pamsim installed")
    return 0


def add_export_fmu_parser(sub) -> None:
    """Add the ``export-fmu`` subcommand to the ``pamsim`` parser's subparsers."""
    parser = sub.add_parser("export-fmu", help="export a scenario's knee as an FMI 2.0 "
                                               "co-simulation FMU (needs the fmi extra)")
    parser.add_argument("scenario", help="scenario file (TOML): plant, start, time step")
    # not ``args.out``: pamsim's check of an output folder does not apply to a file, which
    # a second export replaces
    parser.add_argument("--out", dest="fmu", metavar="FILE.fmu", required=True,
                        help="the FMU file to write, e.g. knee.fmu (replaced if it exists)")
    parser.set_defaults(func=_cmd_export_fmu)
