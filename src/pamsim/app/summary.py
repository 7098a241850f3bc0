"""The status area of the page: status line, the run's warnings and the metrics table, in a box
of fixed size whose texts change in place.

A new ``text`` of a Bokeh ``Div`` makes the browser lay the whole page out again (every
plot measures its axes anew), which costs a slider step tens of milliseconds. Here the
markup is written once; each run changes only the contents of text nodes
(``bokeh.models.dom.Text``), which the browser redraws without any other layout.
The table's markup changes only when a run is pinned or the pin cleared.
"""
from __future__ import annotations

from bokeh.models import Pane, dom

from pamsim.app.session import Run, metric_texts

#: The rows of the metrics table: (label, key of :func:`~pamsim.app.session.metric_texts`).
ROWS = (("RMSE [deg]", "rmse"), ("max |e| [deg]", "max_error"), ("NRMSE [%]", "nrmse"),
        ("air use [NL]", "air"))
PROBLEM_COLOUR, STATUS_COLOUR, WARNING_COLOUR = "#b00020", "#333", "#8a4b00"
#: Height of the warnings' lines [px]; longer warnings scroll inside it.
WARNINGS_HEIGHT = 62
#: What each warning line starts with (``pamsim run`` prints ``pamsim: warning: ``).
WARNING_PREFIX = "warning: "


class SummaryBox:
    """Status line and the run's warnings over the Table II metrics of this run (and of the
    pinned run).

    Parameters
    ----------
    name : str
        Model name of the box (scripts find the status in its ``.status`` element, the
        warnings, one per line, in its ``.warnings`` element, and the metrics in cells
        ``td.now`` / ``td.pinned`` with a ``data-metric`` key).
    width, height : int
        Fixed size of the box [px].
    """

    def __init__(self, name: str, width: int, height: int):
        self._status = dom.Text(content="")
        self._status_line = dom.Span(children=[self._status], style={"color": STATUS_COLOUR})
        self._warnings = dom.Text(content="")
        self._warnings_lines = dom.Span(children=[self._warnings])
        # a text node per cell, in a span (the markup holds elements, not bare text nodes);
        # the pinned run's column is made at the first pin
        self._cells: dict[tuple[str, str], dom.Text] = {}
        self._spans: dict[tuple[str, str], dom.Span] = {}
        self._add_column("now")
        self._table = dom.HTML(html=self._table_html(pinned=False))
        self._body = dom.Div(children=[self._table], style={"opacity": "1"})
        status = dom.HTML(html=["<div class='status' style='font-size:12px;margin-bottom:4px'>",
                                self._status_line, "</div>",
                                "<div class='warnings' style='font-size:11px;white-space:pre-wrap;"
                                f"color:{WARNING_COLOUR};height:{WARNINGS_HEIGHT}px;"
                                "overflow-y:auto;margin-bottom:4px'>", self._warnings_lines,
                                "</div>"])
        self.model = Pane(elements=[status, self._body], name=name,
                          styles={"width": f"{width}px", "height": f"{height}px",
                                  "overflow": "hidden"})
        self._pinned = False

    @property
    def warnings(self) -> str:
        """The warnings shown, one per line (:func:`warning_text`)."""
        return self._warnings.content

    def show(self, status: str, problem: bool, current: Run | None, pinned: Run | None) -> None:
        """Show ``status`` (red if ``problem``, the warnings and metrics then greyed), the
        warnings of the run on show and the metrics."""
        self._status.content = status
        self._status_line.style = {"color": PROBLEM_COLOUR if problem else STATUS_COLOUR}
        self._body.style = {"opacity": "0.45" if problem else "1"}
        self._warnings.content = warning_text(current)
        self._warnings_lines.style = {"opacity": "0.45" if problem else "1"}
        if pinned is not None and ("pinned", ROWS[0][1]) not in self._cells:
            self._add_column("pinned")
        for which, run in (("now", current), ("pinned", pinned)):
            if (which, ROWS[0][1]) in self._cells:
                for key, text in metric_texts(run).items():
                    self._cells[which, key].content = text
        if (pinned is not None) != self._pinned:
            self._pinned = pinned is not None
            self._table.html = self._table_html(self._pinned)

    def _add_column(self, which: str) -> None:
        for _, key in ROWS:
            self._cells[which, key] = dom.Text(content="")
            self._spans[which, key] = dom.Span(children=[self._cells[which, key]])

    def _table_html(self, pinned: bool) -> list:
        """The table's markup around the text nodes of the cells."""
        html = ["<table style='border-collapse:collapse;font-size:13px' cellpadding='3'>"
                "<tr><th></th><th>this run</th>" + ("<th>pinned</th>" if pinned else "") + "</tr>"]
        for label, key in ROWS:
            html += [f"<tr><td>{label}</td><td class='now' data-metric='{key}'>",
                     self._spans["now", key], "</td>"]
            if pinned:
                html += [f"<td class='pinned' data-metric='{key}'>", self._spans["pinned", key],
                         "</td>"]
            html.append("</tr>")
        html.append("</table><div style='color:#666;font-size:11px'>Table II metrics over the "
                    "run; air drawn from the supply in normal litres (ISO 8778 ANR, 1.185 g per "
                    "litre)" + ("; pinned run: grey dashed lines" if pinned else "") + "</div>")
        return html


def warning_text(run: Run | None) -> str:
    """The warnings of ``run`` as the page shows them: one line each, ``warning: `` and the
    words ``pamsim run`` prints after ``pamsim: warning: ``."""
    if run is None:
        return ""
    return "\n".join(WARNING_PREFIX + line for line in run.warnings)
