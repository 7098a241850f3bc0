"""The Bokeh document of one browser tab for a plant scenario: the leg, or a plant of your own.

The page of :mod:`pamsim.app.page` for a scenario whose ``[plant]`` names a ``kind``
(:mod:`pamsim.scenarios.plant`): every control writes one scenario field into the tab's
:class:`~pamsim.app.plant_session.PlantSession`, which validates it as ``pamsim check`` does
and runs it as ``pamsim run`` does; a bad value is shown as that message under its control,
and the plots keep the last valid run. Runs go to the server's worker threads as the knee's
do (:class:`~pamsim.app.page.Tab`).

On show: each tracked coordinate against its reference, the errors, the pressures, the valve
commands and the muscle forces against time, the metrics of each coordinate and their
aggregate (the rows of ``compare.csv``) and the air drawn; and, for a plant that draws its
stick figure (its module's ``pose_points``, as the leg's), the mechanism at a chosen instant
beside the reference's pose (faint), with a time slider and a Play button that animates it
in real time in the browser (no server traffic while it plays), a marker on every time plot
following it.

Models carry names, for scripts and tests: ``current`` (the plotted data, thinned by
:func:`~pamsim.app.session.plot_data`), ``summary`` (status, metrics table: cells
``td[data-row][data-metric]``), ``frames`` (one row per animation frame: ``t``, ``x0..``,
``y0..``, ``rx0..``, ``ry0..``), ``pose`` (the figure shown), ``pose_time`` (the slider),
``play``, ``input:<path>`` and ``slider:<path>`` for each number and ``input:<path>`` for each
switch (``plant.hip.locked``), ``reference_kind:<coordinate>``, ``controller_kind``,
``error:<path>`` and ``error:general`` (made when they first have a message), and the
buttons ``download_toml``, ``download_csv``, ``download_png``.
"""
from __future__ import annotations

import dataclasses
import html
import math

import numpy as np
from bokeh.document import Document
from bokeh.events import RangesUpdate
from bokeh.layouts import column, row
from bokeh.models import (
    Button,
    ColumnDataSource,
    CustomJS,
    Div,
    GridBox,
    Range1d,
    Select,
    Slider,
    Span,
)
from bokeh.plotting import figure

from pamsim.app.controls import number_control
from pamsim.app.page import (
    CONTROLS_WIDTH,
    LINE_WIDTH,
    ChoiceRow,
    NumberRow,
    Tab,
    _heading,
)
from pamsim.app.plant_session import (
    PlantSession,
    evaluate,
    figure_extent,
    lookup,
    metric_rows,
    panels,
    signal_labels,
)
from pamsim.app.runs import RunPool, compute_run
from pamsim.app.session import Outcome, plot_data

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
           "#17becf")
REFERENCE_COLOUR = "#555555"

# The stick figure at the slider's time: the frame nearest to it, and the plots' markers.
POSE_JS = """
const d = frames.data;
const n = d.t.length;
if (n == 0) { return; }
const dt = n > 1 ? d.t[1] - d.t[0] : 1.0;
const i = Math.max(0, Math.min(n - 1, Math.round((slider.value - d.t[0]) / dt)));
let points = 0;
while (("x" + points) in d) { points++; }
const x = [], y = [], rx = [], ry = [];
for (let j = 0; j < points; j++) {
    x.push(d["x" + j][i]); y.push(d["y" + j][i]);
    rx.push(d["rx" + j][i]); ry.push(d["ry" + j][i]);
}
pose.data = {x: x, y: y, rx: rx, ry: ry};
for (const span of spans) { span.location = d.t[i]; }
"""

# Play or pause: the slider runs on in real time from where it is (from the start once it
# has reached the end), in the browser alone.
PLAY_JS = """
const key = "pamsim_play_" + button.id;
if (window[key]) {
    clearInterval(window[key]);
    window[key] = null;
    button.label = "Play";
    return;
}
const d = frames.data;
if (d.t.length < 2) { return; }
const dt = d.t[1] - d.t[0];
const from = slider.value >= slider.end - 0.5 * dt ? slider.start : slider.value;
const started = performance.now();
button.label = "Pause";
window[key] = setInterval(() => {
    let t = from + (performance.now() - started) / 1000.0;
    if (t >= slider.end) {
        t = slider.end;
        clearInterval(window[key]);
        window[key] = null;
        button.label = "Play";
    }
    slider.value = t;
}, 1000.0 * dt);
"""


class PlantPage(Tab):
    """The document of one tab for a plant scenario, bound to its own
    :class:`~pamsim.app.plant_session.PlantSession`.

    Parameters are those of :class:`~pamsim.app.page.Page`.
    """

    def __init__(self, doc: Document, scenario, runs: RunPool | None = None,
                 start: tuple[Outcome, dict | None] | None = None):
        self._start_tab(doc, runs)
        self.session = PlantSession(scenario)
        self.labels = signal_labels(scenario)
        self.rows: dict[str, NumberRow | ChoiceRow] = {}
        self._shown: list[NumberRow | ChoiceRow] = []
        self._items: list = []
        self.general_error: Div | None = None
        self._status, self._stale = "", False
        self.signals: dict | None = None
        self.window: tuple[float, float] | None = None
        self._redraw_scheduled = False
        spec = self.session.spec

        self.reference_kinds = {}
        for c in self.session.coordinates:
            select = Select(title=f"{c}: shape", value=self.session.reference_kind(c),
                            options=list(self.session.reference_kinds(c)), width=200,
                            name=f"reference_kind:{c}")
            select.on_change("value", lambda attr, old, new, c=c: self._shape_chosen(c, new))
            self.reference_kinds[c] = select
        self.controller_kind = Select(
            title="controller", value=self.session.controller, width=CONTROLS_WIDTH - 20,
            options=[(k, self.session.controller_label(k)) for k in self.session.controller_kinds],
            name="controller_kind")
        self.controller_kind.on_change("value", self._controller_chosen)
        self._headings = {name: _heading(name) for name in ("Reference", "Plant", "Controller",
                                                             "Run")}
        self.controls = GridBox(width=CONTROLS_WIDTH, spacing=(2, 5))
        self._show_controls()

        self.summary = Div(text="", width=420, name="summary")
        buttons = []
        for name, label, handler in (
                ("download_toml", "Scenario (TOML)", self._download_toml),
                ("download_csv", "Time series (CSV)", self._download_csv),
                ("download_png", "Figure (PNG)", self._download_png)):
            button = Button(label=label, name=name, width=130)
            button.on_click(handler)
            buttons.append(button)

        # what is plotted: the start run's signals (a pair the plant lacks is not shown)
        if start is None and runs is None:  # a document without a server: run here, now
            start = self._compute(self.session.snapshot())
        columns = start[1] if start is not None else None
        plotted = ({k: v for k, v in columns.items() if not k.startswith("pose_")}
                   if columns is not None else None)
        self.plotted = (tuple(plotted) if plotted is not None else
                        ("time_s", *self._all_columns()))
        self.panels = panels(spec, dict.fromkeys(self.plotted), self.labels)
        self.source = ColumnDataSource(data={c: [] for c in self.plotted}, name="current")
        self.x_range = Range1d(0.0, 1.0, reset_start=0.0, reset_end=1.0)
        self.spans: list[Span] = []
        plots = self._plots()
        figure_view = self._pose_view(columns)

        about = f"scenario <b>{html.escape(scenario.name)}</b>"
        if scenario.description:
            about += f": {html.escape(scenario.description.rstrip('.'))}"
        header = Div(text=f"<h2 style='margin:4px 0'>pamsim: {html.escape(spec.description)}"
                          f"</h2><div style='color:#444'>{about}. Every change re-runs the "
                          "simulation on this computer.</div>", sizing_mode="stretch_width")
        left = column(self.summary, row(*buttons))
        top = row(left, figure_view) if figure_view is not None else left
        results = column(top, plots, sizing_mode="stretch_width")
        if start is not None:
            self._show_outcome(*start)
        else:
            self._show_summary()
        with doc.models.freeze():
            doc.add_root(column(header, row(self.controls, results, sizing_mode="stretch_width"),
                                sizing_mode="stretch_width"))
            doc.add_root(self.download)
        doc.title = f"pamsim app: {scenario.name}"
        if start is None and runs is not None:
            self._schedule()

    def _compute(self, data: dict):
        return compute_run(data, evaluate)

    def _all_columns(self) -> tuple[str, ...]:
        """Every signal the page could plot (when the start run failed)."""
        spec = self.session.spec
        names = []
        for t in spec.tracked:
            names += [t.name, f"reference_{t.name}", f"error_{t.name}"]
        names += [s.name for s in spec.states if s.unit == "Pa"]
        names += [c.name for c in spec.commands]
        names += [s.name for s in spec.outputs if s.unit == "N"]
        return tuple(names)

    # controls

    def _label(self, path: str) -> str:
        """A field's name below its section, an item of a list named by its ``name``
        (``plant.pairs.0.valve.max_area_mm2``: ``hip: valve.max_area_mm2``)."""
        section, rest = path.split(".", 1)
        parts = rest.split(".")
        for k, part in enumerate(parts):
            if part.isdigit():
                item = lookup(self.session.data, ".".join([section, *parts[:k + 1]]))
                name = item.get("name") if isinstance(item, dict) else None
                head = f"{'.'.join(parts[:k])}[{part}]" if not isinstance(name, str) else name
                return f"{head}: {'.'.join(parts[k + 1:])}"
        return rest

    def _row(self, path: str):
        """The control of ``path``: a switch for a bool field, else a number; made when first
        asked for, at the session's value."""
        model, name = self.session.owner(path)
        value = self.session.value(path)
        existing = self.rows.get(path)
        if model.model_fields[name].annotation is bool:
            if existing is None:
                existing = self.rows[path] = ChoiceRow(self, path, self._label(path),
                                                       ("false", "true"), value)
            elif existing.value != value:
                existing.update(value)
            return existing
        section = path.rsplit(".", 1)[0]
        control = dataclasses.replace(number_control(model, name, section, value),
                                      label=self._label(path))
        if existing is None:
            existing = self.rows[path] = NumberRow(self, control, value)
        elif existing not in self._shown or existing.input.value != value:
            existing.update(control, value)
        return existing

    def _show_controls(self):
        s, h = self.session, self._headings
        items = [h["Reference"]]
        for c in s.coordinates:
            items += [self.reference_kinds[c], *[self._row(p) for p in s.reference_paths(c)]]
        items += [h["Plant"], *[self._row(p) for p in s.plant_paths]]
        items += [h["Controller"], self.controller_kind,
                  *[self._row(p) for p in s.controller_paths()]]
        items += [h["Run"], self._row("simulation.duration_s")]
        self._shown = [item for item in items if isinstance(item, (NumberRow, ChoiceRow))]
        self._layout_controls(items)

    def changed(self, path: str, value):
        """A control changed: record it and simulate soon."""
        try:
            self.session.set_value(path, value)
        except ValueError as error:
            self._show_problems([str(error)])
            self._show_summary()
            return
        self._schedule()

    def _shape_chosen(self, coordinate: str, kind):
        try:
            self.session.set_reference_kind(coordinate, kind)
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
        for path in [p for p in self.rows if p.startswith("controller.")]:
            del self.rows[path]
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
        signals = {c: np.asarray(columns[c]) if c in columns
                   else np.full(columns["time_s"].size, math.nan) for c in self.plotted}
        self.signals = signals
        end = float(signals["time_s"][-1])
        if end != self.x_range.reset_end:
            self.window = None
            self.x_range.update(start=0.0, end=end, reset_start=0.0, reset_end=end)
        self.source.data = plot_data(signals, self.window)
        self._show_frames(columns)
        self._show_summary()

    def _show_summary(self):
        """Status line over the metrics table: per coordinate and ``all``, and the air."""
        run = self.session.current
        status = self._status or ("Simulating..." if run is None else "")
        colour = "#b00020" if self._stale else "#333"
        cells = "".join(f"<th style='padding:0 8px'>{h}</th>" for h in
                        ("coordinate", "RMSE", "max |e|", "NRMSE [%]"))
        body = ""
        for label, *values in metric_rows(run, self.session.coordinates):
            key = label.split(" ", 1)[0]
            body += (f"<tr><td>{html.escape(label)}</td>" + "".join(
                f"<td data-row='{html.escape(key)}' data-metric='{metric}' "
                f"style='text-align:right;padding:0 8px'>{value}</td>"
                for metric, value in zip(("rmse", "max_error", "nrmse"), values)) + "</tr>")
        air = ("" if run is None or run.air_NL is None else
               f"<div>air drawn from the supply: <span data-metric='air'>{run.air_NL:.2f}"
               "</span> NL (ISO 8778)</div>")
        opacity = "0.5" if self._stale else "1"
        text = (f"<div class='status' style='color:{colour};margin-bottom:4px'>"
                f"{html.escape(status)}</div><table style='opacity:{opacity};"
                f"border-collapse:collapse'><tr>{cells}</tr>{body}</table>{air}")
        if self.summary.text != text:
            self.summary.text = text

    # plots

    def _plots(self):
        figures = []
        for k, (ylabel, lines) in enumerate(self.panels):
            fig = figure(height=165, sizing_mode="stretch_width", x_range=self.x_range,
                         tools="xpan,xwheel_zoom,box_zoom,reset", toolbar_location="right",
                         y_axis_label=ylabel, title=None)
            drawn = [name for name, _ in lines if not name.startswith("reference_")]
            for name, label in lines:
                colour = (REFERENCE_COLOUR if name.startswith("reference_")
                          else COLOURS[drawn.index(name) % len(COLOURS)])
                fig.line("time_s", name, source=self.source, line_color=colour,
                         line_width=LINE_WIDTH, legend_label=label, name=f"line:{name}")
            fig.legend.location = "top_right"
            fig.legend.click_policy = "hide"
            fig.legend.label_text_font_size = "10px"
            fig.legend.background_fill_alpha = 0.6
            fig.on_event(RangesUpdate, self._zoomed)
            span = Span(location=0.0, dimension="height", line_color="#777777",
                        line_dash="dotted", line_width=1, syncable=False)
            fig.add_layout(span)  # the stick figure's instant
            self.spans.append(span)
            figures.append(fig)
        figures[-1].xaxis.axis_label = "time [s]"
        # a column of plots, not a gridplot: beside another plot (the stick figure) Bokeh
        # lays a stretching gridplot out at no width
        return column(*figures, sizing_mode="stretch_width")

    def _pose_view(self, columns):
        """The stick figure, its time slider and Play button (None: the plant draws none)."""
        frames = _frames(columns)
        if frames is None and not hasattr(self.session.module, "pose_points"):
            self.frames = None
            return None
        self.frames = ColumnDataSource(data=frames or {"t": []}, name="frames")
        self.pose = ColumnDataSource(data={"x": [], "y": [], "rx": [], "ry": []}, name="pose",
                                     syncable=False)
        x0, x1, y0, y1 = figure_extent(_frame_arrays(frames)) if frames else (-1, 1, -1, 1)
        view = figure(width=290, height=290, match_aspect=True, title="pose (reference faint)",
                      x_range=Range1d(x0, x1), y_range=Range1d(y0, y1), tools="",
                      toolbar_location=None, x_axis_label="x [m]", y_axis_label="y [m]")
        self.pose_ranges = (view.x_range, view.y_range)
        view.line("rx", "ry", source=self.pose, line_color="#2ca02c", line_width=6,
                  line_alpha=0.35)
        view.line("x", "y", source=self.pose, line_color="#1f77b4", line_width=5)
        view.scatter("x", "y", source=self.pose, size=9, fill_color="white",
                     line_color="#1f77b4")
        end = float(frames["t"][-1]) if frames else 1.0
        step = float(frames["t"][1] - frames["t"][0]) if frames and len(frames["t"]) > 1 else 0.04
        self.pose_time = Slider(start=0.0, end=end, value=0.0, step=step, title="time [s]",
                                width=190, name="pose_time", syncable=False)
        self.play = Button(label="Play", width=90, name="play")
        args = {"frames": self.frames, "pose": self.pose, "slider": self.pose_time,
                "spans": self.spans}
        self._pose_js = CustomJS(args=args, code=POSE_JS)
        self.pose_time.js_on_change("value", self._pose_js)
        self.frames.js_on_change("data", self._pose_js)
        self.play.js_on_click(CustomJS(args={"button": self.play, "slider": self.pose_time,
                                             "frames": self.frames}, code=PLAY_JS))
        self._show_pose_at(0)
        return row(view, column(Div(text="<b>stick figure</b>: drag the time or press Play",
                                    width=190), self.pose_time, self.play))

    def _show_frames(self, columns):
        """A new run's poses: the frames, the slider's span, the figure's extent."""
        frames = _frames(columns)
        if self.frames is None or frames is None:
            return
        arrays = _frame_arrays(frames)
        self.frames.data = frames
        end = float(frames["t"][-1])
        self.pose_time.update(end=end, value=min(self.pose_time.value, end))
        x0, x1, y0, y1 = figure_extent(arrays)
        self.pose_ranges[0].update(start=x0, end=x1)
        self.pose_ranges[1].update(start=y0, end=y1)
        self._show_pose_at(int(round(self.pose_time.value / max(self.pose_time.step, 1e-9))))

    def _show_pose_at(self, index: int):
        """The pose of frame ``index`` as the page opens (the browser draws the others)."""
        data = self.frames.data
        times = data.get("t")
        if times is None or len(times) == 0:
            return
        i = min(max(index, 0), len(times) - 1)
        points = sum(1 for k in data if k[:1] == "x" and k[1:].isdigit())
        self.pose.data = {key: [float(data[f"{key}{j}"][i]) for j in range(points)]
                          for key in ("x", "y", "rx", "ry")}

    def _zoomed(self, event: RangesUpdate):
        window = None if event.x0 is None or event.x1 is None else (event.x0, event.x1)
        if self.signals is not None and window is not None:
            time = self.signals["time_s"]
            if window[0] <= time[0] and window[1] >= time[-1]:
                window = None
        if window == self.window:
            return
        self.window = window
        if not self._redraw_scheduled:
            self._redraw_scheduled = True
            self.doc.add_next_tick_callback(self._redraw)

    def _redraw(self):
        self._redraw_scheduled = False
        if self.signals is not None:
            self.source.data = plot_data(self.signals, self.window)

    # buttons

    def _download_toml(self):
        self._download(self.session.scenario_toml, "application/toml")

    def _download_csv(self):
        self._download(self.session.timeseries_csv, "text/csv")

    def _download_png(self):
        self._download(self.session.figure_png, "image/png")


def _frames(columns) -> dict | None:
    """The frames source's columns from a run's ``pose_`` entries (None: no poses)."""
    if columns is None or "pose_t" not in columns:
        return None
    frames = {"t": np.asarray(columns["pose_t"])}
    for key in ("x", "y", "rx", "ry"):
        values = np.asarray(columns[f"pose_{key}"])
        for j in range(values.shape[1]):
            frames[f"{key}{j}"] = values[:, j]
    return frames


def _frame_arrays(frames: dict) -> dict:
    """``{"x": (n, k), ...}`` from the frames source's columns."""
    return {key: np.column_stack([frames[k] for k in sorted(
        (k for k in frames if k[len(key):].isdigit() and k.startswith(key)),
        key=lambda k: int(k[len(key):]))]) for key in ("x", "y", "rx", "ry")}
