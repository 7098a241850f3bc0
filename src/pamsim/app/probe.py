"""Open many sessions of the page at once, without a browser: time to first plot, early leavers.

A session here does what a browser tab does on the wire, and no more: it requests the page
over HTTP (the server makes the tab's document then), opens the websocket with the session
token the page carries, pulls the document (Bokeh's ``PULL-DOC-REQ``) and reads the
server's ``PATCH-DOC`` messages until the plotted data (the ``current`` source, see
:mod:`pamsim.app.page`) arrive. It speaks Bokeh's own protocol (:mod:`bokeh.protocol`) but
builds no Bokeh models: the messages are only parsed, so that a hundred sessions cost the
measuring process little beside the server.

A session that stays can then enter a value into a number box, as a person does, and wait
for the plot of the run it makes (which the server's pool of workers simulates). A session
can also leave early, as a closed tab or a dropped connection does (:data:`LEAVE_POINTS`).

:func:`open_sessions` runs them concurrently on one event loop; :func:`tracebacks` reads
a server log for Python tracebacks. Used by ``benchmarks/bench_app_sessions.py`` and the
tests; nothing here is needed to serve the page.
"""
from __future__ import annotations

import asyncio
import json
import re
import time
from dataclasses import dataclass

#: Where an early leaver leaves: after the page request (a tab closed while loading), right
#: after opening the websocket (closed properly), right after asking for the document with
#: the connection dropped (a browser killed), or once the document arrived, right after
#: sending what a browser sends when it has drawn the page (the plots' sizes), dropped too.
LEAVE_POINTS = ("page", "socket", "pull", "patch")


@dataclass
class SessionTiming:
    """What one session saw, in seconds from its page request (None: it did not get there)."""

    page_s: float | None = None  # the page's HTML received
    document_s: float | None = None  # the document pulled over the websocket
    first_plot_s: float | None = None  # the plotted data received
    rerun_s: float | None = None  # from sending a change to its plotted data (if asked)
    left: str | None = None  # where it left early (one of LEAVE_POINTS), or None
    error: str | None = None  # what went wrong, or None


def _websocket_url(url: str) -> str:
    return re.sub(r"^http", "ws", url.rstrip("/")) + "/ws"


def _find_source(node, name: str) -> tuple[str | None, bool]:
    """``(id, has data)`` of the model named ``name`` in a serialized document."""
    stack = [node]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            attributes = item.get("attributes")
            if isinstance(attributes, dict) and attributes.get("name") == name:
                return item.get("id"), _has_rows(attributes.get("data"))
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    return None, False


def _has_rows(data) -> bool:
    """Whether a serialized ``ColumnDataSource.data`` holds a non-empty ``time_s``."""
    if not isinstance(data, dict):
        return False
    for key, value in data.get("entries", []):
        if key == "time_s":
            if isinstance(value, list):
                return len(value) > 0
            shape = value.get("shape") if isinstance(value, dict) else None
            return bool(shape) and shape[0] > 0
    return False


def _data_event(events, source_id: str) -> bool:
    """Whether PATCH-DOC ``events`` give source ``source_id`` non-empty data."""
    for event in events:
        model = event.get("model") or event.get("column_source") or {}
        if model.get("id") != source_id:
            continue
        if event.get("kind") == "ModelChanged" and event.get("attr") == "data":
            if _has_rows(event.get("new")):
                return True
        elif event.get("kind") in ("ColumnDataChanged", "ColumnsStreamed"):
            return True
    return False


def _drop(socket) -> None:
    """Drop a websocket's connection without the closing handshake (a killed browser)."""
    socket.protocol.stream.close()


async def _send_events(socket, events: list[dict]) -> None:
    """Send ``events`` as one PATCH-DOC message (what a browser sends for a change)."""
    header = {"msgid": f"probe-{id(events)}", "msgtype": "PATCH-DOC"}
    for part in (header, {}, {"events": events}):
        await socket.write_message(json.dumps(part))


async def _send_sizes(socket, doc) -> None:
    """Send the PATCH-DOC a browser sends once it has laid the page out: each figure's size."""
    events = []
    stack = [doc]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            if item.get("type") == "object" and item.get("name") == "Figure" and "id" in item:
                events += [{"kind": "ModelChanged", "model": {"id": item["id"]}, "attr": attr,
                            "new": value} for attr, value in (("inner_width", 936),
                                                              ("inner_height", 148))]
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    await _send_events(socket, events)


async def one_session(url: str, leave: str | None = None, timeout: float = 120.0,
                      source: str = "current", change: tuple[str, object] | None = None,
                      http=None) -> SessionTiming:
    """Open the page at ``url`` the way a browser tab does and wait for its first plot.

    Parameters
    ----------
    url : str
        The page, ``http://127.0.0.1:<port>/``.
    leave : str or None
        Leave early at this point (one of :data:`LEAVE_POINTS`), or stay to the first plot.
    timeout : float
        Longest wait for the first plot (and the change's) [s]; the session is then
        abandoned.
    source : str
        Name of the data source whose data are the plot.
    change : (name, value) or None
        After the first plot, set the ``value`` of the widget named ``name`` (a number box,
        ``"input:controller.kp_per_rad"``) as a browser does when a value is entered, and
        wait for the plot of the run it makes.
    http : tornado.httpclient.AsyncHTTPClient or None
        The client for the page request (default: Tornado's shared one, which holds requests
        beyond its tenth back in a queue).
    """
    from bokeh.client.websocket import WebSocketClientConnectionWrapper
    from bokeh.protocol import Protocol
    from bokeh.protocol.receiver import Receiver
    from tornado.httpclient import AsyncHTTPClient, HTTPRequest
    from tornado.websocket import websocket_connect

    timing = SessionTiming(left=leave)
    started = time.perf_counter()
    socket = None
    try:
        async with asyncio.timeout(timeout):
            response = await (http or AsyncHTTPClient()).fetch(
                url, request_timeout=timeout, connect_timeout=timeout)
            timing.page_s = time.perf_counter() - started
            found = re.search(r'"token":"([^"]+)"', response.body.decode("utf-8", "replace"))
            if found is None:
                raise RuntimeError("the page carries no session token")
            if leave == "page":
                return timing
            socket = await websocket_connect(HTTPRequest(_websocket_url(url)),
                                             subprotocols=["bokeh", found.group(1)],
                                             max_message_size=200 * 1024 * 1024)
            if leave == "socket":
                return timing
            protocol, receiver = Protocol(), Receiver(Protocol())
            wrapper = WebSocketClientConnectionWrapper(socket)

            async def next_message():
                while True:
                    fragment = await socket.read_message()
                    if fragment is None:
                        raise RuntimeError("the server closed the connection")
                    message = await receiver.consume(fragment)
                    if message is not None:
                        return message

            ack = await next_message()
            if ack.msgtype != "ACK":
                raise RuntimeError(f"first message {ack.msgtype}, not ACK")
            await protocol.create("PULL-DOC-REQ").send(wrapper)
            if leave == "pull":
                _drop(socket)
                return timing
            source_id, plotted, document = None, False, None
            while True:
                message = await next_message()
                if message.msgtype == "PULL-DOC-REPLY":
                    timing.document_s = time.perf_counter() - started
                    document = message.content["doc"]
                    source_id, plotted = _find_source(document, source)
                    if source_id is None:
                        raise RuntimeError(f"the document has no model named {source!r}")
                    if leave == "patch":
                        await _send_sizes(socket, message.content["doc"])
                        _drop(socket)
                        return timing
                elif message.msgtype == "PATCH-DOC" and source_id is not None:
                    plotted = _data_event(message.content.get("events", []), source_id)
                if plotted:
                    timing.first_plot_s = time.perf_counter() - started
                    break
            if change is not None:
                name, value = change
                widget, _ = _find_source(document, name)
                if widget is None:
                    raise RuntimeError(f"the document has no model named {name!r}")
                sent = time.perf_counter()
                await _send_events(socket, [{"kind": "ModelChanged", "model": {"id": widget},
                                             "attr": "value", "new": value}])
                while True:
                    message = await next_message()
                    if message.msgtype == "PATCH-DOC" and _data_event(
                            message.content.get("events", []), source_id):
                        timing.rerun_s = time.perf_counter() - sent
                        break
            return timing
    except TimeoutError:
        timing.error = f"no plot within {timeout:g} s"
    except Exception as error:  # a measurement: record it, let the others go on
        timing.error = f"{type(error).__name__}: {error}"
    finally:
        if socket is not None and socket.protocol is not None:
            socket.close()
    return timing


async def open_sessions(url: str, count: int, leavers: int = 0, timeout: float = 120.0,
                        spread_s: float = 0.0, change: tuple[str, object] | None = None
                        ) -> tuple[list[SessionTiming], list[SessionTiming]]:
    """``count`` sessions that wait for their first plot (then make ``change``, see
    :func:`one_session`) and ``leavers`` that leave early, all at once (started within
    ``spread_s`` seconds); returns ``(stayed, left)``."""
    leave_at = [LEAVE_POINTS[k % len(LEAVE_POINTS)] for k in range(leavers)]
    plan = [None] * count + leave_at
    # the leavers among the others, as they come in a crowd
    plan = [plan[k] for k in sorted(range(len(plan)), key=lambda k: (k * 7919) % len(plan))]

    from tornado.httpclient import AsyncHTTPClient

    # every session's page request at once, as tabs of their own make them
    http = AsyncHTTPClient(force_instance=True, max_clients=max(10, len(plan)))

    async def delayed(k: int, leave: str | None) -> SessionTiming:
        if spread_s > 0.0 and len(plan) > 1:
            await asyncio.sleep(spread_s * k / (len(plan) - 1))
        return await one_session(url, leave, timeout, change=None if leave else change,
                                 http=http)

    try:
        timings = await asyncio.gather(*(delayed(k, leave) for k, leave in enumerate(plan)))
    finally:
        http.close()
    stayed = [t for t in timings if t.left is None]
    left = [t for t in timings if t.left is not None]
    return stayed, left


def run_sessions(url: str, count: int, leavers: int = 0, timeout: float = 120.0,
                 spread_s: float = 0.0, change: tuple[str, object] | None = None
                 ) -> tuple[list[SessionTiming], list[SessionTiming]]:
    """:func:`open_sessions` on a new event loop (from synchronous code)."""
    return asyncio.run(open_sessions(url, count, leavers, timeout, spread_s, change))


def tracebacks(log: str) -> list[str]:
    """The Python tracebacks in a server's log text, each as its lines up to the error."""
    found, current = [], None
    for line in log.splitlines():
        if line.startswith("Traceback (most recent call last)"):
            if current:
                found.append("\n".join(current))
            current = [line]
        elif current is not None:
            current.append(line)
            if line and not line[0].isspace():  # the exception line ends it
                found.append("\n".join(current))
                current = None
    if current:
        found.append("\n".join(current))
    return found
