"""Serve the page: a Bokeh server on the loopback interface, one document per browser tab, one
pool of worker threads for every tab's simulations."""
from __future__ import annotations

import socket
import sys
import time
from functools import partial

from pamsim.scenarios import Scenario

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def free_port(address: str) -> int:
    """A TCP port free on ``address`` now (the OS picks it)."""
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.bind((address, 0))
        return probe.getsockname()[1]


def warm_up(scenario, runs=None):
    """Prepare the server before it takes its first tab, and say so in its log.

    The scenario's run is made once (:func:`~pamsim.app.runs.start_run`): that loads its
    compiled kernel into this process, where every tab's runs find it, and every new tab
    opens with that run instead of simulating. One page is built and dropped, so that the
    first tab does not pay for Bokeh's first use. A scenario that fails here is still
    served: the page shows why.

    Returns
    -------
    (Outcome, dict or None)
        The start run, for :func:`~pamsim.app.page.build_document`.
    """
    from bokeh.document import Document

    from pamsim.app.page import build_document
    from pamsim.app.runs import start_run

    started = time.perf_counter()
    if isinstance(scenario, Scenario):
        start, plant = start_run(scenario), "the knee"
    else:  # a plant scenario: the leg, or a plant of your own
        from pamsim.app.plant_session import PlantSession, evaluate

        start = start_run(scenario, PlantSession, evaluate)
        plant = f"the {scenario.spec.kind} plant"
    build_document(Document(), scenario, start=start)
    outcome = start[0]
    if outcome.run is not None:
        what = (f"the compiled kernel of {plant}, {scenario.controller.kind} controller and "
                f"{scenario.simulation.method} is loaded and the scenario run once, for every "
                "tab")
    else:
        what = f"the scenario does not run ({outcome.problems[0]}); every tab shows why"
    workers = f"; runs go to {runs.workers} worker threads" if runs is not None else ""
    print(f"pamsim app: warmed up in {time.perf_counter() - started:.1f} s: {what}{workers}",
          file=sys.stderr, flush=True)
    return start


def serve(scenario, port: int = 5006, address: str = "127.0.0.1") -> None:
    """Serve the page for ``scenario`` at ``http://address:port/`` until interrupted.

    Every tab's simulations run on one pool of worker threads
    (:class:`~pamsim.app.runs.RunPool`, its size from the cores), never on the event loop
    that serves the tabs; the compiled kernels are loaded once per server process and
    shared by every tab (:func:`warm_up`).

    Parameters
    ----------
    scenario : Scenario or PlantScenario
        Where every new tab starts (a knee's scenario, or a plant scenario's: the leg's).
    port : int
        TCP port; 0 for a free one.
    address : str
        Interface to listen on; the loopback interface (this computer only) by default.
    """
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler
    from bokeh.server.server import Server
    from bokeh.settings import settings

    from pamsim.app.page import build_document
    from pamsim.app.runs import RunPool

    settings.resources.set_value("server")  # BokehJS from the installed package, never a CDN
    # the page's document is checked by the tests (test_app), not again for every tab
    settings.perform_document_validation.set_value(False)
    runs = RunPool()
    start = warm_up(scenario, runs)
    port = port or free_port(address)
    hosts = {address} | ({"127.0.0.1", "localhost"} if address in LOOPBACK else set())
    origins = sorted(f"{h}:{port}" for h in hosts if ":" not in h)  # Bokeh lists no IPv6 origin
    application = Application(FunctionHandler(partial(build_document, scenario=scenario,
                                                      runs=runs, start=start)))
    try:
        # no keep-alive pings. A tab that leaves while the server is still handling one of
        # its messages leaves a closed connection whose close handler runs only once that
        # message is done; Bokeh's keep-alive, pinging it meanwhile, detaches its session,
        # and the close handler then fails on the missing session (an AssertionError and its
        # traceback in the log for such tabs). Tornado's own pings fail on such a connection
        # too. A browser closes its connection when its tab closes or its process ends; only
        # a computer that vanishes from the network without a word leaves its tab's session
        # until the server stops (the pings kept idle connections open through proxies,
        # which the page, served to this computer or a local network, has none of).
        server = Server({"/": application}, address=address, port=port,
                        allow_websocket_origin=origins, num_procs=1, keep_alive_milliseconds=0)
    except OSError as error:
        runs.shutdown()
        raise OSError(f"cannot listen on {address} port {port}: {error.strerror or error}; "
                      "choose another with --port (0: any free port)") from None
    server.start()
    shown = f"[{address}]" if ":" in address else address
    if address not in LOOPBACK:
        print(f"pamsim app: listening on {address}: anyone who can reach this computer there "
              "can use the page", file=sys.stderr)
    print(f"pamsim app: {scenario.name!r} at http://{shown}:{port}/  (Ctrl-C stops the server)",
          flush=True)
    try:
        server.io_loop.start()
    finally:
        runs.shutdown()
