"""The ``pamsim app`` subcommand: serve the interactive page for a scenario.

``pamsim app [SCENARIO] [--port N] [--address A]`` loads the scenario (the paper's knee
with the sine reference when none is given), prints the page's address and serves it
until Ctrl-C. Without the ``app`` extra it says which command installs it and exits
with status 2. This module imports nothing heavy: :func:`pamsim.cli.build_parser` calls
:func:`add_app_parser` for every command.
"""
from __future__ import annotations

INSTALL_HINT = "pip install -e '.[app]'"


def add_app_parser(subparsers) -> None:
    """Register the ``app`` subcommand on ``subparsers`` (from ``add_subparsers``)."""
    parser = subparsers.add_parser(
        "app", help="interactive page: change the plant, the gains and the reference, see the "
                    "knee (or the leg) respond",
        description="Serve a page on this computer where every change of the reference, the "
                    "plant or the controller re-runs the simulation and redraws angle, error, "
                    "pressures, valve command and forces, with the Table II metrics and the "
                    "air used; for a plant scenario (the leg), each joint against its "
                    "reference and the leg's stick figure, animated on demand. Needs the app "
                    "extra: " + INSTALL_HINT)
    parser.add_argument("scenario", nargs="?", metavar="SCENARIO",
                        help="scenario file (TOML) the page starts from (default: the paper's "
                             "knee, sine reference)")
    parser.add_argument("--port", type=int, default=5006, metavar="N",
                        help="TCP port (5006); 0 for any free port")
    parser.add_argument("--address", default="127.0.0.1", metavar="A",
                        help="interface to listen on (default 127.0.0.1: this computer only)")
    parser.set_defaults(func=run_app)


def run_app(args) -> int:
    """Load the scenario and serve the page; 0 when stopped with Ctrl-C."""
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be in [0, 65535]; got {args.port}")
    try:
        import bokeh  # noqa: F401
    except ImportError:
        raise ValueError("pamsim app needs the page's optional dependencies (Bokeh); install "
                         f"them with: {INSTALL_HINT}  (or pip install 'pamsim[app]')") from None
    from pamsim.app.server import serve
    from pamsim.scenarios import load_scenario

    if args.scenario is None:
        from pamsim.studies.paper import paper_scenarios

        scenario = paper_scenarios()["sine"]
    else:
        from pamsim.checks.files import file_kind, refuse_other_kind

        if file_kind(args.scenario) == "plant":  # the leg, or a plant of your own
            from pamsim.scenarios.plant import load_plant_scenario

            scenario = load_plant_scenario(args.scenario)
        else:
            refuse_other_kind(args.scenario, "knee")
            scenario = load_scenario(args.scenario)
    try:
        serve(scenario, port=args.port, address=args.address)
    except KeyboardInterrupt:
        print("pamsim app: stopped")
    return 0
