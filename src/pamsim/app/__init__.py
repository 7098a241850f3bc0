"""``pamsim app``: an interactive page to change the knee's plant, controller and reference.

Each change re-runs :func:`pamsim.simulate` on the server (the page holds no model of its
own) and redraws angle and reference, error, pressures, valve command and muscle forces,
with the Table II metrics and the air drawn from the supply. The page is served by a
Bokeh server on the loopback interface; every script and style sheet it loads comes
from the installed ``bokeh`` package, so it works with no network.

The server simulates on a pool of worker threads shared by every tab, never on the event
loop that serves them, and loads the compiled kernels once (:mod:`pamsim.app.runs`).

Importing this package loads neither Bokeh nor the page: :mod:`pamsim.app.controls`,
:mod:`pamsim.app.session`, :mod:`pamsim.app.runs` and :mod:`pamsim.app.air` are plain
Python, and :mod:`pamsim.app.page`, :mod:`pamsim.app.server` and :mod:`pamsim.app.probe`
(many sessions at once, for the benchmark and the tests) need the ``app`` extra
(``pip install -e '.[app]'``).
"""
