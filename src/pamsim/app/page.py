"""The Bokeh document of one browser tab: controls, plots, metrics, downloads.

Every control writes one scenario field into the tab's :class:`~pamsim.app.session.Session`;
the session validates and simulates on the server, and the page draws what it returns.
A bad value (out of range, empty, a combination the model rejects) is shown as the
message ``pamsim check`` or ``pamsim run`` would print, under the control it is about,
and the plots keep the last valid run.

Models carry names, so that scripts can find them (``Bokeh.documents[0].get_model_by_name``):
``current`` and ``pinned`` (the plotted data, columns
:data:`~pamsim.app.session.PLOT_COLUMNS`, thinned by :func:`~pamsim.app.session.plot_data`),
``line:<column>`` (the current run's line of each column),
``summary`` (status line and metrics), ``download``,
``input:<path>`` and ``slider:<path>`` for each number (``path`` a dotted scenario field
such as ``controller.kp_per_rad``, ``controller.pid.kp_per_rad`` or
``disturbances.torque.torque_Nm``), ``input:<path>`` for each choice
(``plant.valve.layout``, ``disturbances.torque.kind``), ``error:<path>`` and
``error:general``, ``reference_kind``, ``controller_kind`` (the gain rows are made anew
for the chosen kind's fields), and the buttons ``pin``, ``unpin``,
``download_toml``, ``download_csv``, ``download_png``.
"""
from __future__ import annotations

import asyncio
import base64
import html
import logging
import math
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from functools import partial

import numpy as np
from bokeh.document import Document, without_document_lock
from bokeh.events import RangesUpdate
from bokeh.layouts import column, gridplot, row
from bokeh.models import (
    Button,
    ColumnDataSource,
    CustomJS,
    DataRange1d,
    Div,
    NumericInput,
    Range1d,
    Select,
    Slider,
)
from bokeh.plotting import figure

from pamsim.app.controls import (
    CONTROLLERS,
    LAW_FIELDS,
    LAYOUT_PATH,
    REFERENCE_KINDS,
    STATIC_LAW_PATH,
    TORQUE_FIELDS,
    NumberControl,
    choices,
    controller_controls,
    disturbance_controls,
    law_controls,
    law_fields_used,
    model_at,
    model_controls,
    plant_controls,
    reference_controls,
    reference_fields,
    simulation_controls,
)
from pamsim.app.session import (
    PANELS,
    PINNED_COLOUR,
    PLOT_COLUMNS,
    Outcome,
    Session,
    plot_columns,
    plot_data,
    problem_target,
)
from pamsim.app.summary import SummaryBox
from pamsim.scenarios import Scenario

log = logging.getLogger(__name__)

#: The thread simulations run on, one for every tab of the server: the compiled loop holds the
#: interpreter while it runs, so more threads would not run more at once.
_WORKER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pamsim-app")

ERROR_STYLE = {"color": "#b00020", "font-size": "12px", "white-space": "pre-wrap"}
CONTROLS_WIDTH = 470
#: Width of the plotted lines [px]: at most one pixel, which the browser strokes as a hairline,
#: several times faster than a wider line of a thousand points
LINE_WIDTH = 1.0

# Runs in the browser when the server puts a file into the ``download`` source: a Blob saved
# under the given name. The content was made in memory; nothing is read from the disk.
DOWNLOAD_JS = """
const d = source.data;
if (d.filename.length == 0) { return; }
let body = d.content[0];
if (d.encoding[0] == "base64") {
    const raw = atob(body);
    body = new Uint8Array(raw.length);
    for (let i = 0; i < raw.length; i++) { body[i] = raw.charCodeAt(i); }
}
const url = URL.createObjectURL(new Blob([body], {type: d.mime[0]}));
const link = document.createElement("a");
link.href = url;
link.download = d.filename[0];
document.body.appendChild(link);
link.click();
setTimeout(() => { URL.revokeObjectURL(url); link.remove(); }, 1000);
"""

# Runs in the browser when a legend entry is clicked: its line shows or hides with it.
LEGEND_JS = """
cb_obj.document.get_model_by_name("line:%(name)s").visible = cb_obj.visible;
"""


def _number(value):
    """A browser number as a float (ints too); anything else unchanged, for validation."""
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class NumberRow:
    """A slider and a number box for one scenario field, its unit, range and message."""

    def __init__(self, page: Page, control: NumberControl, value):
        self.page, self.control = page, control
        path = control.path
        self.digits = max(0, -math.floor(math.log10(control.step))) + 2
        self.label = Div(text=_label(control), width=190)
        self.slider = Slider(start=control.slider_start, end=control.slider_end,
                             value=self._on_slider_scale(value), step=control.step,
                             show_value=False, title="", width=150, name=f"slider:{path}")
        # no low/high on the box: a value out of range reaches the server, which answers
        # with pamsim check's message beside the control instead of silently clamping it
        self.input = NumericInput(value=value, mode="int" if control.integer else "float",
                                  width=95, name=f"input:{path}",
                                  description=f"{control.description}; allowed {control.allowed}")
        self.error = Div(text="", visible=False, width=CONTROLS_WIDTH - 20, styles=ERROR_STYLE,
                         name=f"error:{path}")
        self.slider.on_change("value", self._slid)
        self.input.on_change("value", self._typed)
        self.layout = column(row(self.label, self.slider, self.input), self.error)

    def update(self, control: NumberControl, value) -> None:
        """Show ``control`` (same field, maybe another parameter set's bounds) at ``value``."""
        self.control = control
        with self.page.sync():
            self.label.text = _label(control)
            self.slider.update(start=control.slider_start, end=control.slider_end,
                               step=control.step, value=self._on_slider_scale(value))
            self.input.update(low=control.low, high=control.high, value=value)

    def _on_slider_scale(self, value) -> float:
        c = self.control
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            return c.slider_start
        return min(max(float(value), c.slider_start), c.slider_end)

    def _slid(self, attr, old, new):
        if self.page.syncing:
            return
        value = round(float(new), self.digits)  # drop the slider's binary noise (7.0100000001)
        if self.control.integer:
            value = int(round(value))
        with self.page.sync():
            self.input.value = value
        self.page.changed(self.control.path, value)

    def _typed(self, attr, old, new):
        if self.page.syncing:
            return
        value = new if self.control.integer else _number(new)
        if isinstance(value, float) and math.isfinite(value):
            with self.page.sync():
                if self.control.admits(value):  # widen the slider to a valid value typed
                    self.slider.start = min(self.slider.start, value)
                    self.slider.end = max(self.slider.end, value)
                self.slider.value = self._on_slider_scale(value)
        self.page.changed(self.control.path, value)


class ChoiceRow:
    """A drop-down for a field with named options (``Literal`` or bool), e.g. interpolation."""

    def __init__(self, page: Page, path: str, title: str, options: tuple[str, ...], value):
        self.page, self.path = page, path
        self.is_bool = options == ("false", "true")
        shown = ("true" if value else "false") if self.is_bool else str(value)
        self.select = Select(title=title, value=shown, options=list(options), width=200,
                             name=f"input:{path}")
        self.error = Div(text="", visible=False, width=CONTROLS_WIDTH - 20, styles=ERROR_STYLE,
                         name=f"error:{path}")
        self.select.on_change("value", self._chosen)
        self.layout = column(self.select, self.error)

    def update(self, value) -> None:
        """Show ``value``."""
        with self.page.sync():
            self.select.value = ("true" if value else "false") if self.is_bool else str(value)

    def _chosen(self, attr, old, new):
        if self.page.syncing:
            return
        value = (new == "true") if self.is_bool and new in ("true", "false") else new
        self.page.changed(self.path, value)


class Page:
    """The document of one tab, bound to its own :class:`Session`."""

    def __init__(self, doc: Document, scenario: Scenario):
        self.doc, self.session = doc, Session(scenario)
        self.syncing = False
        self._busy = self._dirty = False
        self._redraw_scheduled = False
        self.rows: dict[str, NumberRow | ChoiceRow] = {}
        # the plotted data, thinned to what the plots can show (plot_data); the full signals
        # stay here, for a zoom to show every sample of its window
        self.sources = {which: ColumnDataSource(data={name: [] for name in PLOT_COLUMNS},
                                                name=which)
                        for which in ("current", "pinned")}
        self.signals: dict[str, dict | None] = {"current": None, "pinned": None}
        self.window: tuple[float, float] | None = None
        self.download = ColumnDataSource(
            data={"filename": [], "mime": [], "encoding": [], "content": [], "serial": []},
            name="download")
        self.download.js_on_change("data", CustomJS(args={"source": self.download},
                                                    code=DOWNLOAD_JS))
        self._downloads = 0

        # status line and metrics in one box of fixed size, whose texts change in place
        self.summary = SummaryBox("summary", width=560, height=175)
        self._status, self._stale = "", False
        self.general_error = Div(text="", visible=False, width=CONTROLS_WIDTH - 20,
                                 styles=ERROR_STYLE, name="error:general")
        self.reference_kind = Select(title="reference", value=self.session.reference_kind,
                                     options=list(self.session.reference_kinds), width=200,
                                     name="reference_kind")
        self.reference_kind.on_change("value", self._reference_kind_chosen)
        self.controller_kind = Select(title="controller", value=self.session.controller,
                                      options=[(k, c.label) for k, c in CONTROLLERS.items()],
                                      width=CONTROLS_WIDTH - 20, name="controller_kind")
        self.controller_kind.on_change("value", self._controller_chosen)
        self.reference_box = column()
        self.controller_box = column()
        self._build_reference_rows()
        self._build_controller_rows()
        plant_rows = [self._number_row(c, self.session.value(c.path))
                      for c in plant_controls(self.session.data)]
        plant_rows.append(self._choice_row(STATIC_LAW_PATH, "static force law"))
        plant_rows += [self._number_row(c, self.session.value(c.path))
                       for c in law_controls(self.session.data)]
        self._show_law_rows()
        plant_rows.append(self._choice_row(LAYOUT_PATH, "valve layout"))
        disturbance_rows = [self._choice_row("disturbances.torque.kind", "torque disturbance")]
        disturbance_rows += [self._number_row(c, self.session.value(c.path))
                             for c in disturbance_controls(self.session.data)]
        model_rows = [self._number_row(c, self.session.value(c.path))
                      for c in model_controls(self.session.data)]
        self._show_torque_rows()
        run_rows = [self._number_row(c, self.session.value(c.path))
                    for c in simulation_controls(self.session.data)]

        buttons = [("pin", "Pin this run", self._pin), ("unpin", "Clear pin", self._unpin),
                   ("download_toml", "Scenario (TOML)", self._download_toml),
                   ("download_csv", "Time series (CSV)", self._download_csv),
                   ("download_png", "Figure (PNG)", self._download_png)]
        button_models = []
        for name, label, handler in buttons:
            button = Button(label=label, name=name, width=130)
            button.on_click(handler)
            button_models.append(button)

        about = f"scenario <b>{html.escape(scenario.name)}</b>"
        if scenario.description:
            about += f": {html.escape(scenario.description.rstrip('.'))}"
        header = Div(text=f"<h2 style='margin:4px 0'>pamsim: knee driven by two pneumatic "
                          f"muscles</h2><div style='color:#444'>{about}. Every change re-runs "
                          "the simulation on this computer.</div>", sizing_mode="stretch_width")
        controls = column(
            self.general_error,
            _heading("Reference"), self.reference_kind, self.reference_box,
            _heading("Plant"), *[r.layout for r in plant_rows],
            _heading("Controller"), self.controller_kind, self.controller_box,
            _heading("Disturbances"), *[r.layout for r in disturbance_rows],
            _heading("Controller's model of the plant"), *[r.layout for r in model_rows],
            _heading("Run"), *[r.layout for r in run_rows],
            width=CONTROLS_WIDTH)
        plots = self._plots()
        results = column(row(self.summary.model, column(*button_models)), plots,
                         sizing_mode="stretch_width")
        doc.add_root(column(header, row(controls, results, sizing_mode="stretch_width"),
                            sizing_mode="stretch_width"))
        doc.add_root(self.download)  # not drawn: carries files to the browser
        doc.title = f"pamsim app: {scenario.name}"
        self._evaluate()

    # controls

    def _number_row(self, control: NumberControl, value) -> NumberRow:
        number_row = NumberRow(self, control, value)
        self.rows[control.path] = number_row
        return number_row

    def _build_reference_rows(self):
        """One row per field of any reference kind, made once; a kind shows its own."""
        kinds = self.session.reference_kinds
        names = list(dict.fromkeys(n for kind in kinds for n in reference_fields(kind)))
        layouts = []
        for name in names:
            path = f"reference.{name}"
            kind = next(k for k in kinds if name in reference_fields(k))
            model = REFERENCE_KINDS[kind]
            value = self.session.value(path)
            if value is None:
                value = model.model_fields[name].default
            if choices(model, name) is None and model.model_fields[name].annotation is not bool:
                control = {c.path: c for c in reference_controls(kind, {})}[path]
                layouts.append(self._number_row(control, value).layout)
            else:
                options = choices(model, name) or ("false", "true")
                choice = ChoiceRow(self, path, name, options, value)
                self.rows[path] = choice
                layouts.append(choice.layout)
        self.reference_box.children = layouts
        self._show_reference_rows()

    def _show_reference_rows(self):
        kind = self.session.reference_kind
        shown = set(reference_fields(kind))
        numbers = {c.path: c for c in reference_controls(kind, self.session.data)}
        for path, control_row in self.rows.items():
            if not path.startswith("reference."):
                continue
            control_row.layout.visible = path.split(".", 1)[1] in shown
            if not control_row.layout.visible:
                continue
            if isinstance(control_row, NumberRow):
                control_row.update(numbers[path], self.session.value(path))
            else:
                control_row.update(self.session.value(path))

    def _choice_row(self, path: str, title: str) -> ChoiceRow:
        section, name = path.rsplit(".", 1)
        choice = ChoiceRow(self, path, title, choices(model_at(section), name),
                           self.session.value(path))
        self.rows[path] = choice
        return choice

    def _build_controller_rows(self):
        """The gain rows of the chosen controller, made anew for its fields at each choice."""
        for path in [p for p in self.rows if p.startswith("controller.")]:
            del self.rows[path]
        rows = [self._number_row(c, self.session.value(c.path))
                for c in controller_controls(self.session.controller, self.session.data)]
        self.controller_box.children = [r.layout for r in rows]

    def _show_law_rows(self):
        """Only the coefficients the chosen static law reads, at the session's values."""
        section = STATIC_LAW_PATH.rsplit(".", 1)[0]
        used = law_fields_used(self.session.value(STATIC_LAW_PATH))
        data = self.session.data
        controls = {c.path: c for c in law_controls(data) + plant_controls(data)}
        for name in LAW_FIELDS:
            path = f"{section}.{name}"
            if path in self.rows:
                self.rows[path].layout.visible = name in used
                self.rows[path].update(controls[path], self.session.value(path))

    def _show_torque_rows(self):
        """Only the fields the chosen torque disturbance uses."""
        used = TORQUE_FIELDS.get(self.session.value("disturbances.torque.kind"), ())
        for path, control_row in self.rows.items():
            if path.startswith("disturbances.torque.") and not path.endswith(".kind"):
                control_row.layout.visible = path.rsplit(".", 1)[1] in used

    @contextmanager
    def sync(self):
        """Widgets set from here do not count as the user's changes."""
        self.syncing = True
        try:
            yield
        finally:
            self.syncing = False

    def changed(self, path: str, value):
        """A control changed: record it and simulate on the next tick (changes coalesce)."""
        try:
            self.session.set_value(path, value)
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        if path == "disturbances.torque.kind":
            self._show_torque_rows()
        if path == STATIC_LAW_PATH:
            self._show_law_rows()
        self._schedule()

    def _reference_kind_chosen(self, attr, old, new):
        try:
            self.session.set_reference_kind(new)
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        self._show_reference_rows()
        self._schedule()

    def _controller_chosen(self, attr, old, new):
        try:
            self.session.set_controller(new)
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        self._build_controller_rows()
        self._schedule()

    def _schedule(self):
        """Simulate the edited scenario soon: at once if no run is going, else right after it.

        Runs go to a worker thread, so that the server keeps reading the browser's messages
        meanwhile; changes that arrive during a run make one more run, with the latest values
        (a dragged slider is never more than one run behind).
        """
        self._dirty = True
        if not self._busy:
            self._busy = True
            self.doc.add_next_tick_callback(self._run_in_worker)

    @without_document_lock
    async def _run_in_worker(self):
        # the scenario as it is now, taken before the first await: the callbacks that change
        # it run on this same event loop, none of them in between
        self._dirty = False
        snapshot = self.session.snapshot()
        computed = await asyncio.wrap_future(_WORKER.submit(_compute, snapshot))
        self.doc.add_next_tick_callback(partial(self._finish_run, computed))

    def _finish_run(self, computed):
        self._show_outcome(*computed)
        if self._dirty:
            self.doc.add_next_tick_callback(self._run_in_worker)
        else:
            self._busy = False

    # runs

    def _evaluate(self):
        """Simulate the edited scenario here and now, and show it."""
        self._show_outcome(*_compute(self.session.snapshot()))

    def _show_outcome(self, outcome: Outcome, columns: dict | None):
        outcome = self.session.accept(outcome)
        if outcome.run is None:
            self._show_problems(outcome.problems)
            self._show_summary()
            return
        self._show_problems([])
        self.signals["current"] = columns
        end = float(outcome.run.result.time[-1])
        if end != self.x_range.reset_end:  # a new duration: show all of it
            self.window = None
            self.x_range.update(start=0.0, end=end, reset_start=0.0, reset_end=end)
        self._draw("current")
        self._show_summary()

    def _show_problems(self, problems: list[str]):
        by_target: dict[str | None, list[str]] = {}
        for problem in problems:
            by_target.setdefault(problem_target(problem, self.rows), []).append(problem)
        for path, control_row in self.rows.items():
            _set_message(control_row.error, by_target.get(path, []))
        _set_message(self.general_error, by_target.get(None, []))
        run = self.session.current
        self._stale = bool(problems)
        if problems:
            shown = f"the plots show run {run.number}" if run else "nothing to plot yet"
            self._status = f"Not run: {len(problems)} problem(s) in the scenario; {shown}."
        elif run is not None:
            s = run.scenario.simulation
            self._status = (f"Run {run.number}: {s.duration_s:g} s simulated in "
                            f"{1e3 * run.seconds:.0f} ms ({s.method}, step "
                            f"{1e3 * s.time_step_s:g} ms).")

    def _show_summary(self):
        """The status line over the metrics table (greyed while the scenario is invalid)."""
        self.summary.show(self._status, self._stale, self.session.current, self.session.pinned)

    # plots

    def _plots(self):
        figures = []
        self.pinned_renderers = []
        # one time axis for all plots, set by the server: an auto-ranging axis would be
        # recomputed over every line each time one of them changes
        self.x_range = Range1d(0.0, 1.0, reset_start=0.0, reset_end=1.0)
        # BokehJS rebuilds a legend (its elements and a canvas per entry) whenever anything
        # its entries reach changes, the data of their lines included: the entries stand for
        # look-alike lines of one undrawn point, and a click on one hides the real line with it
        no_data = ColumnDataSource(data={name: np.full(1, np.nan) for name in PLOT_COLUMNS})
        for ylabel, lines in PANELS:
            # the value axis fits the lines in the browser; its bounds are not sent back to
            # the server, which has no use for them (five messages less per run)
            fig = figure(height=175, sizing_mode="stretch_width", y_axis_label=ylabel,
                         tools="xpan,xwheel_zoom,box_zoom,reset", toolbar_location="right",
                         x_range=self.x_range, y_range=DataRange1d(syncable=False))
            for column_name, label, colour in lines:
                pinned = fig.line("time_s", column_name, source=self.sources["pinned"],
                                  line_dash="dashed", color=PINNED_COLOUR, line_width=LINE_WIDTH,
                                  visible=False)
                self.pinned_renderers.append(pinned)
                line = {"color": colour, "line_width": LINE_WIDTH}
                fig.line("time_s", column_name, source=self.sources["current"],
                         name=f"line:{column_name}", **line)
                entry = fig.line("time_s", column_name, source=no_data, legend_label=label,
                                 **line)
                # found by name, not referenced: a reference would tie the legend to the data
                entry.js_on_change("visible", CustomJS(code=LEGEND_JS % {"name": column_name}))
            fig.legend.location = "top_right"
            fig.legend.click_policy = "hide"
            fig.legend.label_text_font_size = "10px"
            fig.legend.background_fill_alpha = 0.6
            fig.on_event(RangesUpdate, self._zoomed)
            figures.append(fig)
        figures[-1].xaxis.axis_label = "time [s]"
        return gridplot([[f] for f in figures], sizing_mode="stretch_width",
                        toolbar_location="right", merge_tools=True)

    def _draw(self, which: str):
        """Send the lines of ``current`` or ``pinned`` for the visible window."""
        signals = self.signals[which]
        if signals is None:
            self.sources[which].data = {name: [] for name in PLOT_COLUMNS}
        else:
            self.sources[which].data = plot_data(signals, self.window)

    def _zoomed(self, event: RangesUpdate):
        """A zoom, a pan or a reset: thin the lines for the new window (coalesced)."""
        window = None if event.x0 is None or event.x1 is None else (event.x0, event.x1)
        signals = self.signals["current"]
        if signals is not None and window is not None:
            time = signals["time_s"]
            if window[0] <= time[0] and window[1] >= time[-1]:
                window = None  # the whole run is on show
        if window == self.window:
            return
        self.window = window
        if not self._redraw_scheduled:
            self._redraw_scheduled = True
            self.doc.add_next_tick_callback(self._redraw)

    def _redraw(self):
        self._redraw_scheduled = False
        self._draw("current")
        self._draw("pinned")

    # buttons

    def _pin(self):
        if self.session.pin() is None:
            return
        self.signals["pinned"] = self.signals["current"]
        self._draw("pinned")
        for renderer in self.pinned_renderers:
            renderer.visible = True
        self._show_summary()

    def _unpin(self):
        self.session.unpin()
        self.signals["pinned"] = None
        self._draw("pinned")
        for renderer in self.pinned_renderers:
            renderer.visible = False
        self._show_summary()

    def _send(self, filename: str, mime: str, content: str | bytes):
        self._downloads += 1
        encoding = "text"
        if isinstance(content, bytes):
            content, encoding = base64.b64encode(content).decode("ascii"), "base64"
        self.download.data = {"filename": [filename], "mime": [mime], "encoding": [encoding],
                              "content": [content], "serial": [self._downloads]}

    def _download(self, make, mime: str):
        try:
            filename, content = make()
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        self._send(filename, mime, content)

    def _download_toml(self):
        self._download(self.session.scenario_toml, "application/toml")

    def _download_csv(self):
        self._download(self.session.timeseries_csv, "text/csv")

    def _download_png(self):
        self._download(self.session.figure_png, "image/png")


def _compute(data: dict) -> tuple[Outcome, dict | None]:
    """A run of scenario dict ``data`` and its plotted signals (in the worker thread)."""
    try:
        outcome = Session.compute(data)
        return outcome, (plot_columns(outcome.run.result) if outcome.run else None)
    except Exception as error:  # a defect of pamsim: say so, keep the page alive
        log.exception("pamsim app: evaluation failed")
        return Outcome(None, [f"internal error ({type(error).__name__}): {error}"]), None


def _label(control: NumberControl) -> str:
    return (f"<b>{html.escape(control.title)}</b><br><span style='color:#666;font-size:11px'>"
            f"allowed {html.escape(control.allowed)}</span>")


def _heading(text: str) -> Div:
    return Div(text=f"<h3 style='margin:10px 0 2px 0'>{html.escape(text)}</h3>")


def _set_message(div: Div, lines: list[str]):
    text = "<br>".join(html.escape(line) for line in lines)
    if div.text != text:
        div.text = text
    div.visible = bool(lines)


def build_document(doc: Document, scenario: Scenario) -> Page:
    """Fill ``doc`` (a new tab's document) with the page for ``scenario``."""
    return Page(doc, scenario)
