"""The Bokeh document of one browser tab: controls, plots, status, metrics, downloads.

Every control writes one scenario field into the tab's :class:`~pamsim.app.session.Session`;
the session validates and simulates, and the page draws what it returns. A bad value (out of
range, empty, a combination the model rejects) is shown as the message ``pamsim check`` or
``pamsim run`` would print, under the control it is about, and the plots keep the last valid
run; the warnings ``pamsim run`` prints for a run (a reference beyond reach, a saturated
valve, an oscillating loop) are shown in the status area with it.

Served (:mod:`pamsim.app.server`), a tab never simulates on the event loop that serves every
tab: its runs go to the server's pool of worker threads (:class:`~pamsim.app.runs.RunPool`),
at most one at a time per tab, and a run takes the tab's newest values when it starts, so that
values superseded while it waited are never run (a dragged slider is never more than one run
behind). A new tab opens with the run of the server's scenario made when the server started.
A document built without a pool (a script, the tests) simulates in place.

A number box sends its value when it is committed (Enter, or leaving the box), not while it
is being typed: deleting one digit of ``300`` runs nothing until the new value is entered.

Models carry names, so that scripts can find them (``Bokeh.documents[0].get_model_by_name``):
``current`` and ``pinned`` (the plotted data, columns
:data:`~pamsim.app.session.PLOT_COLUMNS`, thinned by :func:`~pamsim.app.session.plot_data`),
``line:<column>`` (the current run's line of each column),
``summary`` (status line, warnings and metrics), ``download``,
``input:<path>`` and ``slider:<path>`` for each number (``path`` a dotted scenario field
such as ``controller.kp_per_rad``, ``controller.pid.kp_per_rad`` or
``disturbances.torque.torque_Nm``), ``input:<path>`` for each choice
(``plant.valve.layout``, ``disturbances.torque.kind``), ``heading:<section>`` for the heading
of each disturbance (``heading:disturbances.payload``), ``error:<path>`` and
``error:general`` (made when they first have a message), ``reference_kind``,
``controller_kind`` (the gain rows are made anew for the chosen kind's fields), and the
buttons ``pin``, ``unpin``, ``download_toml``, ``download_csv``, ``download_png``. A control
is made when it is first shown: the fields of another reference shape, static law or torque
disturbance join the document when that one is chosen.
"""
from __future__ import annotations

import asyncio
import base64
import html
import math
from contextlib import contextmanager
from functools import partial

from bokeh.document import Document, without_document_lock
from bokeh.events import RangesUpdate
from bokeh.layouts import column, gridplot, row
from bokeh.models import (
    AllLabels,
    BasicTicker,
    BasicTickFormatter,
    Button,
    CDSView,
    ColumnDataSource,
    CustomJS,
    DataRange1d,
    Div,
    GlyphRenderer,
    Grid,
    GridBox,
    Legend,
    LegendItem,
    Line,
    LinearAxis,
    NumericInput,
    Range1d,
    Select,
    Slider,
)
from bokeh.plotting import figure

from pamsim.app.controls import (
    DISTURBANCE_SECTIONS,
    LAW_FIELDS,
    LAYOUT_PATH,
    REFERENCE_KINDS,
    STATIC_LAW_PATH,
    TORQUE_FIELDS,
    NumberControl,
    choices,
    controller_choice,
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
from pamsim.app.figure import figure_png
from pamsim.app.runs import Latest, RunPool, compute_run
from pamsim.app.session import (
    PANELS,
    PINNED_COLOUR,
    PLOT_COLUMNS,
    Outcome,
    Session,
    plot_data,
    problem_target,
)
from pamsim.app.summary import SummaryBox
from pamsim.scenarios import Scenario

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

# Runs in the browser when a legend entry (a look-alike line named ``legend:<column>``) is
# clicked: the line of that column shows or hides with it.
LEGEND_JS = """
const column = cb_obj.name.slice("legend:".length);
cb_obj.document.get_model_by_name("line:" + column).visible = cb_obj.visible;
"""


def _number(value):
    """A browser number as a float (ints too); anything else unchanged, for validation."""
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class NumberRow:
    """A slider and a number box for one scenario field, its unit and range; its message
    (``error``) is made when it first has one.

    The box sends its value when it is committed (Enter, or leaving the box), never a
    half-typed one; the slider sends each step.
    """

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
        self.error: Div | None = None
        self.slider.on_change("value", self._slid)
        self.input.on_change("value", self._typed)
        self.cells = (self.label, self.slider, self.input)  # one line of the controls' grid

    @property
    def path(self) -> str:
        return self.control.path

    def update(self, control: NumberControl, value) -> None:
        """Show ``control`` (same field, maybe another parameter set's bounds) at ``value``."""
        self.control = control
        with self.page.sync():
            self.label.text = _label(control)
            self.slider.update(start=control.slider_start, end=control.slider_end,
                               step=control.step, value=self._on_slider_scale(value))
            self.input.value = value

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
    """A drop-down for a field with named options (``Literal`` or bool), e.g. interpolation;
    its message (``error``) is made when it first has one."""

    def __init__(self, page: Page, path: str, title: str, options: tuple[str, ...], value):
        self.page, self.path = page, path
        self.is_bool = options == ("false", "true")
        shown = ("true" if value else "false") if self.is_bool else str(value)
        self.select = Select(title=title, value=shown, options=list(options), width=200,
                             name=f"input:{path}")
        self.error: Div | None = None
        self.select.on_change("value", self._chosen)
        self.cells = (self.select,)

    @property
    def value(self):
        """The value shown, as the scenario holds it."""
        shown = self.select.value
        return (shown == "true") if self.is_bool and shown in ("true", "false") else shown

    def update(self, value) -> None:
        """Show ``value``."""
        with self.page.sync():
            self.select.value = ("true" if value else "false") if self.is_bool else str(value)

    def _chosen(self, attr, old, new):
        if self.page.syncing:
            return
        value = (new == "true") if self.is_bool and new in ("true", "false") else new
        self.page.changed(self.path, value)


class Tab:
    """What the pages of the knee and of a plant scenario share: a tab's runs go to the
    server's pool one at a time with the newest values (:meth:`_schedule`), widgets set by
    the server do not count as the user's changes (:meth:`sync`), and files reach the
    browser through the ``download`` source (:meth:`_download`).

    A page calls :meth:`_start_tab` first, and defines ``session`` (with ``snapshot`` and
    ``current``), ``rows`` and ``_shown`` (its controls, and those on show), ``controls``
    (their grid), ``general_error``, ``_show_outcome(outcome, columns)`` and
    ``_show_summary()``; :meth:`_compute` is its evaluation of a scenario dict in a worker
    thread. Problems are shown under the controls they name (:meth:`_show_problems`).
    """

    def _start_tab(self, doc: Document, runs: RunPool | None):
        self.doc, self.runs = doc, runs
        self.syncing = False
        self._busy = False
        self._latest = Latest()
        self._served = doc.session_context is not None
        self._closed = False
        doc.on_session_destroyed(self._session_destroyed)
        self.download = ColumnDataSource(
            data={"filename": [], "mime": [], "encoding": [], "content": [], "serial": []},
            name="download")
        self.download.js_on_change("data", CustomJS(args={"source": self.download},
                                                    code=DOWNLOAD_JS))
        self._downloads = 0

    def _layout_controls(self, items=None):
        """Place ``items`` (default: those placed last) in the grid, one line each, a control's
        message on the line under it."""
        if items is None:
            items = self._items
        self._items = items
        lines = [self.general_error] if self.general_error is not None else []
        for item in items:
            if isinstance(item, (NumberRow, ChoiceRow)):
                lines.append(item.cells)
                if item.error is not None:
                    lines.append(item.error)
            else:
                lines.append(item)
        children = []
        for line, cells in enumerate(lines):
            if isinstance(cells, tuple) and len(cells) > 1:
                children += [(cell, line, k) for k, cell in enumerate(cells)]
            else:
                cell = cells[0] if isinstance(cells, tuple) else cells
                children.append((cell, line, 0, 1, 3))
        if children != list(self.controls.children):
            self.controls.children = children

    def shown(self, path: str) -> bool:
        """Whether the control of scenario field ``path`` is on the page now."""
        return any(r.path == path for r in self._shown)

    def _show_problems(self, problems: list[str]):
        shown = {r.path: r for r in self._shown}
        by_target: dict[str | None, list[str]] = {}
        for problem in problems:
            by_target.setdefault(problem_target(problem, shown), []).append(problem)
        relayout = False
        for control_row in self.rows.values():
            lines = by_target.get(control_row.path, []) if control_row.path in shown else []
            if lines and control_row.error is None:
                control_row.error = _message_div(f"error:{control_row.path}")
                relayout = True
            if control_row.error is not None:
                _set_message(control_row.error, lines)
        general = by_target.get(None, [])
        if general and self.general_error is None:
            self.general_error = _message_div("error:general")
            relayout = True
        if self.general_error is not None:
            _set_message(self.general_error, general)
        if relayout:
            self._layout_controls()
        run = self.session.current
        self._stale = bool(problems)
        if problems:
            shown_run = f"the plots show run {run.number}" if run else "nothing to plot yet"
            self._status = f"Not run: {len(problems)} problem(s) in the scenario; {shown_run}."
        elif run is not None:
            s = run.scenario.simulation
            self._status = (f"Run {run.number}: {s.duration_s:g} s simulated in "
                            f"{1e3 * run.seconds:.0f} ms ({s.method}, step "
                            f"{1e3 * s.time_step_s:g} ms).")

    def _compute(self, data: dict):
        """``(Outcome, columns)`` of scenario dict ``data`` (in a worker thread)."""
        return compute_run(data)

    @contextmanager
    def sync(self):
        """Widgets set from here do not count as the user's changes."""
        self.syncing = True
        try:
            yield
        finally:
            self.syncing = False

    def _schedule(self):
        """Simulate the edited scenario soon, in the server's pool.

        The values wait in :attr:`_latest` for the tab's next run, which takes the newest
        when it starts; a tab has one run in the pool at most, and changes made meanwhile
        make one more run after it, with the newest values.
        """
        self._latest.put(self.session.snapshot())
        if not self._busy:
            self._busy = True
            self.doc.add_next_tick_callback(self._run_in_worker)

    @without_document_lock
    async def _run_in_worker(self):
        if self.runs is None:  # a document without a server's pool: run here
            computed = self._take_and_compute()
        else:
            computed = await asyncio.wrap_future(self.runs.submit(self._take_and_compute))
        if self._alive():  # a tab closed meanwhile has no document to show it in
            self.doc.add_next_tick_callback(partial(self._finish_run, computed))

    def _take_and_compute(self):
        """The run of the newest values (in a worker thread); None if nothing waits."""
        data = self._latest.take()
        if data is None or not self._alive():
            return None
        return self._compute(data)

    def _finish_run(self, computed):
        if computed is not None:
            self._show_outcome(*computed)
        if self._latest.waiting:
            self.doc.add_next_tick_callback(self._run_in_worker)
        else:
            self._busy = False

    def _alive(self) -> bool:
        """Whether the tab's session still exists (always, for a document not served)."""
        return not self._closed and (not self._served or self.doc.session_context is not None)

    def _session_destroyed(self, session_context):
        self._closed = True
        self._latest.take()  # what waited will never be shown

    def _evaluate(self):
        """Simulate the edited scenario here and now, and show it."""
        self._latest.take()
        self._show_outcome(*self._compute(self.session.snapshot()))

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


class Page(Tab):
    """The document of one tab, bound to its own :class:`Session`.

    Parameters
    ----------
    doc : Document
        The tab's document, filled here.
    scenario : Scenario
        Where the tab starts.
    runs : RunPool or None
        The server's worker threads, to which the tab's runs go; None: runs happen in place.
    start : (Outcome, dict) or None
        The run of ``scenario`` already made (:func:`~pamsim.app.runs.start_run`), shown at
        once; None: the tab makes its first run itself.
    """

    def __init__(self, doc: Document, scenario: Scenario, runs: RunPool | None = None,
                 start: tuple[Outcome, dict | None] | None = None):
        self._start_tab(doc, runs)
        self.session = Session(scenario)
        self._redraw_scheduled = False
        self.rows: dict[str, NumberRow | ChoiceRow] = {}
        self._shown: list[NumberRow | ChoiceRow] = []
        # the plotted data, thinned to what the plots can show (plot_data); the full signals
        # stay here, for a zoom to show every sample of its window. The pinned run's source
        # and lines are made at the first pin.
        self.sources = {"current": _plot_source("current")}
        self.signals: dict[str, dict | None] = {"current": None, "pinned": None}
        self.window: tuple[float, float] | None = None

        # status line, warnings and metrics in one box of fixed size, whose texts change in place
        self.summary = SummaryBox("summary", width=560, height=240)
        self._status, self._stale = "", False
        self.general_error: Div | None = None
        self.reference_kind = Select(title="reference", value=self.session.reference_kind,
                                     options=list(self.session.reference_kinds), width=200,
                                     name="reference_kind")
        self.reference_kind.on_change("value", self._reference_kind_chosen)
        self.controller_kind = Select(title="controller", value=self.session.controller,
                                      options=[(k, controller_choice(k).label)
                                               for k in self.session.controller_kinds],
                                      width=CONTROLS_WIDTH - 20, name="controller_kind")
        self.controller_kind.on_change("value", self._controller_chosen)
        self._headings = {name: _heading(name) for name in (
            "Reference", "Plant", "Controller", "Disturbances",
            "Controller's model of the plant", "Run")}
        self._subheadings = {section: _subheading(section, model)
                             for section, model in DISTURBANCE_SECTIONS}
        self._controller_rows: list[NumberRow] = []
        self._build_controller_rows()
        # one grid for every control (label, slider, number box; headings and messages across
        # the three): a row of its own per control would be one more model each
        self.controls = GridBox(width=CONTROLS_WIDTH, spacing=(2, 5))
        self._show_controls()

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
        plots = self._plots()
        results = column(row(self.summary.model, column(*button_models)), plots,
                         sizing_mode="stretch_width")
        # the first run shown before the models join the document, which then takes them in
        # one pass (each change to a model in a document, and each root added, costs a walk
        # over its models)
        if start is not None:
            self._show_outcome(*start)
        elif runs is None:
            self._evaluate()
        else:
            self._show_summary()
        with doc.models.freeze():
            doc.add_root(column(header, row(self.controls, results,
                                            sizing_mode="stretch_width"),
                                sizing_mode="stretch_width"))
            doc.add_root(self.download)  # not drawn: carries files to the browser
        doc.title = f"pamsim app: {scenario.name}"
        if start is None and runs is not None:
            self._schedule()

    # controls

    def _number_row(self, control: NumberControl) -> NumberRow:
        """The row of ``control``'s field, made when first asked for, at the session's value.

        A row already on show keeps its slider's span unless its bounds or its value changed
        (another reference shape's values); one shown again takes ``control``'s span.
        """
        value = self.session.value(control.path)
        number_row = self.rows.get(control.path)
        if number_row is None:
            number_row = self.rows[control.path] = NumberRow(self, control, value)
        elif (number_row not in self._shown or _bounds(number_row.control) != _bounds(control)
              or number_row.input.value != value):
            number_row.update(control, value)
        return number_row

    def _choice_row(self, path: str, title: str, options=None) -> ChoiceRow:
        """The drop-down of ``path``, made when first asked for, at the session's value."""
        choice = self.rows.get(path)
        if choice is None:
            if options is None:
                section, name = path.rsplit(".", 1)
                options = choices(model_at(section), name)
            choice = self.rows[path] = ChoiceRow(self, path, title, options,
                                                 self.session.value(path))
        elif choice.value != self.session.value(path):
            choice.update(self.session.value(path))
        return choice

    def _reference_items(self) -> list:
        """The rows of the chosen reference shape's fields."""
        kind = self.session.reference_kind
        model = REFERENCE_KINDS[kind]
        numbers = {c.path: c for c in reference_controls(kind, self.session.data)}
        items = []
        for name in reference_fields(kind):
            path = f"reference.{name}"
            if path in numbers:
                items.append(self._number_row(numbers[path]))
            else:
                options = choices(model, name) or ("false", "true")
                items.append(self._choice_row(path, name, options))
        return items

    def _build_controller_rows(self):
        """The gain rows of the chosen controller, made anew for its fields at each choice."""
        for path in [p for p in self.rows if p.startswith("controller.")]:
            del self.rows[path]
        self._controller_rows = [self._number_row(c) for c in
                                 controller_controls(self.session.controller, self.session.data)]

    def _plant_items(self) -> list:
        """Plant rows, the static law and only the coefficients it reads, the valve layout."""
        data = self.session.data
        used = law_fields_used(self.session.value(STATIC_LAW_PATH))
        items = [self._number_row(c) for c in plant_controls(data)
                 if c.path.rsplit(".", 1)[1] not in LAW_FIELDS
                 or c.path.rsplit(".", 1)[1] in used]
        items.append(self._choice_row(STATIC_LAW_PATH, "static force law"))
        items += [self._number_row(c) for c in law_controls(data)
                  if c.path.rsplit(".", 1)[1] in used]
        items.append(self._choice_row(LAYOUT_PATH, "valve layout"))
        return items

    def _disturbance_items(self) -> list:
        """Each disturbance under a heading of its own; the torque's fields its kind uses."""
        controls = disturbance_controls(self.session.data)
        used = TORQUE_FIELDS.get(self.session.value("disturbances.torque.kind"), ())
        items = []
        for section, _ in DISTURBANCE_SECTIONS:
            items.append(self._subheadings[section])
            if section == "disturbances.torque":
                items.append(self._choice_row(f"{section}.kind", "torque disturbance"))
            items += [self._number_row(c) for c in controls
                      if c.path.rsplit(".", 1)[0] == section
                      and (section != "disturbances.torque" or c.path.rsplit(".", 1)[1] in used)]
        return items

    def _show_controls(self):
        """Lay the controls out: the rows now shown, each followed by its message if it has one."""
        h = self._headings
        items = [h["Reference"], self.reference_kind, *self._reference_items(),
                 h["Plant"], *self._plant_items(),
                 h["Controller"], self.controller_kind, *self._controller_rows,
                 h["Disturbances"], *self._disturbance_items(),
                 h["Controller's model of the plant"],
                 *[self._number_row(c) for c in model_controls(self.session.data)],
                 h["Run"], *[self._number_row(c) for c in simulation_controls(self.session.data)]]
        self._shown = [item for item in items if isinstance(item, (NumberRow, ChoiceRow))]
        self._layout_controls(items)

    def changed(self, path: str, value):
        """A control changed: record it and simulate soon (changes coalesce)."""
        try:
            self.session.set_value(path, value)
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        if path in ("disturbances.torque.kind", STATIC_LAW_PATH):
            self._show_controls()
        self._schedule()

    def _reference_kind_chosen(self, attr, old, new):
        try:
            self.session.set_reference_kind(new)
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        self._show_controls()
        self._schedule()

    def _controller_chosen(self, attr, old, new):
        try:
            self.session.set_controller(new)
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        self._build_controller_rows()
        self._show_controls()
        self._schedule()

    # runs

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

    def _show_summary(self):
        """The status line and warnings over the metrics table (greyed while the scenario is
        invalid)."""
        status = self._status
        if not status and self.session.current is None:
            status = "Simulating..."
        self.summary.show(status, self._stale, self.session.current, self.session.pinned)

    # plots

    def _plots(self):
        self._figures = []
        self._pinned_renderers: list[GlyphRenderer] = []
        # one time axis for all plots, set by the server: an auto-ranging axis would be
        # recomputed over every line each time one of them changes
        self.x_range = Range1d(0.0, 1.0, reset_start=0.0, reset_end=1.0)
        # BokehJS rebuilds a legend (its elements and a canvas per entry) whenever anything
        # its entries reach changes, the data of their lines included: the entries stand for
        # look-alike lines of one undrawn point, and a click on one hides the real line with it
        no_data = ColumnDataSource(data={name: [math.nan] for name in PLOT_COLUMNS})
        self._views = {"current": CDSView(), "legend": CDSView()}
        legend_js = CustomJS(code=LEGEND_JS)
        # the axes' tick positions, labels and formats: one of each for every axis
        ticks = {"ticker": BasicTicker(), "formatter": BasicTickFormatter(),
                 "major_label_policy": AllLabels()}
        for ylabel, lines in PANELS:
            # the value axis fits the lines in the browser; its bounds are not sent back to
            # the server, which has no use for them (five messages less per run)
            fig = figure(height=175, sizing_mode="stretch_width",
                         tools="xpan,xwheel_zoom,box_zoom,reset", toolbar_location="right",
                         x_range=self.x_range, y_range=DataRange1d(syncable=False), title=None,
                         x_axis_type=None, y_axis_type=None)
            fig.add_layout(LinearAxis(**ticks), "below")
            fig.add_layout(LinearAxis(axis_label=ylabel, **ticks), "left")
            fig.add_layout(Grid(dimension=0, ticker=ticks["ticker"]))
            fig.add_layout(Grid(dimension=1, ticker=ticks["ticker"]))
            items = []
            for column_name, label, colour in lines:
                fig.renderers.append(self._line(self.sources["current"], self._views["current"],
                                                column_name, colour, name=f"line:{column_name}"))
                entry = self._line(no_data, self._views["legend"], column_name, colour,
                                   name=f"legend:{column_name}")
                fig.renderers.append(entry)
                entry.js_on_change("visible", legend_js)
                items.append(LegendItem(label=label, renderers=[entry]))
            fig.add_layout(Legend(items=items, location="top_right", click_policy="hide",
                                  label_text_font_size="10px", background_fill_alpha=0.6))
            fig.on_event(RangesUpdate, self._zoomed)
            self._figures.append((fig, lines))
        figures = [f for f, _ in self._figures]
        figures[-1].xaxis.axis_label = "time [s]"
        return gridplot([[f] for f in figures], sizing_mode="stretch_width",
                        toolbar_location="right", merge_tools=True)

    @staticmethod
    def _line(source, view, column_name: str, colour: str, name: str | None = None,
              dash: str = "solid") -> GlyphRenderer:
        """A line of ``column_name`` against time: the glyph alone (nothing on the page is
        selected or muted, so the renderer needs no other glyphs; the browser makes its own
        if ever asked), sharing its source's view with the source's other lines."""
        return GlyphRenderer(data_source=source, view=view, name=name,
                             glyph=Line(x="time_s", y=column_name, line_color=colour,
                                        line_width=LINE_WIDTH, line_dash=dash))

    def _pinned_lines(self, visible: bool):
        """Show or hide the pinned run's lines (dashed, grey, behind), made at the first pin."""
        if not self._pinned_renderers and visible:
            view = CDSView()
            for fig, lines in self._figures:
                made = [self._line(self.sources["pinned"], view, column_name, PINNED_COLOUR,
                                   dash="dashed") for column_name, _, _ in lines]
                self._pinned_renderers += made
                fig.renderers = made + list(fig.renderers)
        for renderer in self._pinned_renderers:
            renderer.visible = visible

    def _draw(self, which: str):
        """Send the lines of ``current`` or ``pinned`` for the visible window."""
        if which not in self.sources:  # nothing pinned yet
            return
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
        if self.signals["pinned"] is not None:
            self._draw("pinned")

    # buttons

    def _pin(self):
        if self.session.pin() is None:
            return
        self.signals["pinned"] = self.signals["current"]
        self.sources.setdefault("pinned", _plot_source("pinned"))
        self._draw("pinned")
        self._pinned_lines(True)
        self._show_summary()

    def _unpin(self):
        self.session.unpin()
        self.signals["pinned"] = None
        self._draw("pinned")
        self._pinned_lines(False)
        self._show_summary()

    def _download_toml(self):
        self._download(self.session.scenario_toml, "application/toml")

    def _download_csv(self):
        self._download(self.session.timeseries_csv, "text/csv")

    def _download_png(self):
        self._download(lambda: figure_png(self.session), "image/png")


def _plot_source(name: str) -> ColumnDataSource:
    return ColumnDataSource(data={column_name: [] for column_name in PLOT_COLUMNS}, name=name)


def _label(control: NumberControl) -> str:
    return (f"<b>{html.escape(control.title)}</b><br><span style='color:#666;font-size:11px'>"
            f"allowed {html.escape(control.allowed)}</span>")


def _bounds(control: NumberControl) -> tuple:
    return (control.low, control.low_open, control.high, control.high_open, control.unit)


def _heading(text: str) -> Div:
    return Div(text=f"<h3 style='margin:10px 0 2px 0'>{html.escape(text)}</h3>")


def _subheading(section: str, model) -> Div:
    """The heading of one disturbance: its scenario table and what it does (the first line
    of its parameter set's docstring), e.g. ``[disturbances.payload]: The payload at the end
    of the shank changes during the run.``"""
    summary = (model.__doc__ or "").strip().splitlines()[0].replace("``", "").rstrip(".")
    return Div(text=f"<div style='margin:6px 0 0 0;font-size:12px'><b>[{html.escape(section)}]"
                    f"</b> <span style='color:#555'>{html.escape(summary)}</span></div>",
               width=CONTROLS_WIDTH - 20, name=f"heading:{section}")


def _message_div(name: str) -> Div:
    return Div(text="", visible=False, width=CONTROLS_WIDTH - 20, styles=ERROR_STYLE, name=name)


def _set_message(div: Div, lines: list[str]):
    text = "<br>".join(html.escape(line) for line in lines)
    if div.text != text:
        div.text = text
    if div.visible != bool(lines):
        div.visible = bool(lines)


def build_document(doc: Document, scenario, runs: RunPool | None = None,
                   start: tuple[Outcome, dict | None] | None = None):
    """Fill ``doc`` (a new tab's document) with the page for ``scenario``: a knee's
    :class:`Page`, or a plant scenario's :class:`~pamsim.app.plant_page.PlantPage`."""
    if not isinstance(scenario, Scenario):
        from pamsim.app.plant_page import PlantPage

        return PlantPage(doc, scenario, runs, start)
    return Page(doc, scenario, runs, start)
