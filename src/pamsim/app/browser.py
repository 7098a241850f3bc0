"""Drive the page from a script, in headless Chromium: the tests, the benchmark, screenshots.

Needs Selenium and a Chromium with its driver (Debian: ``apt-get install chromium
chromium-driver``); nothing here is needed to serve the page. :func:`start_server` runs
``pamsim app --port 0`` as a child process and reads the address it prints;
:class:`PageDriver` finds Bokeh models by name (see :mod:`pamsim.app.page`) and works their
widgets the way a person does: typing into a number box, picking from a list, clicking.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import urlsplit

CHROMIUM = os.environ.get("PAMSIM_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("PAMSIM_CHROMEDRIVER", "/usr/bin/chromedriver")


def browser_missing() -> str | None:
    """Why the page cannot be driven here (one line), or None when it can."""
    try:
        import bokeh  # noqa: F401
        import selenium  # noqa: F401
    except ImportError as error:
        return f"{error.name} is not installed (pip install -e '.[test]')"
    for path in (CHROMIUM, CHROMEDRIVER):
        if not (Path(path).is_file() and os.access(path, os.X_OK)):
            return f"{path} not found (apt-get install chromium chromium-driver)"
    return None


def start_server(scenario: str | Path | None = None, timeout: float = 180.0,
                 log: str | Path | None = None):
    """Start ``pamsim app`` on a free loopback port; returns ``(process, url)``.

    The first start of a machine compiles the kernels, hence the long ``timeout`` [s].
    ``log`` is a file that receives the server's log (its standard error); without it the
    log is discarded once the server is up.
    """
    command = [sys.executable, "-m", "pamsim.cli", "app", "--port", "0", "--address",
               "127.0.0.1"]
    if scenario is not None:
        command.insert(4, str(scenario))
    log_file = open(log, "w", encoding="utf-8") if log is not None else None
    try:
        process = subprocess.Popen(command, stdout=subprocess.PIPE,
                                   stderr=log_file if log_file else subprocess.PIPE, text=True)
    finally:
        if log_file is not None:
            log_file.close()  # the child holds its own copy
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        found = re.search(r"http://127\.0\.0\.1:\d+/", line)
        if found:
            if log is None:  # nobody reads the log: never let a full pipe stop the server
                threading.Thread(target=_drain, args=(process.stderr,), daemon=True).start()
            threading.Thread(target=_drain, args=(process.stdout,), daemon=True).start()
            return process, found.group(0)
    process.kill()
    text = Path(log).read_text(encoding="utf-8") if log is not None else process.stderr.read()
    raise RuntimeError(f"pamsim app did not start: {text[-2000:]}")


def _drain(stream) -> None:
    """Read a child's output to its end, discarding it."""
    for _ in iter(stream.readline, ""):
        pass


def chromium(download_dir: str | Path, width: int = 1500, height: int = 1150):
    """A headless Chromium WebDriver that saves downloads into ``download_dir``."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu",
                     "--disable-dev-shm-usage", f"--window-size={width},{height}",
                     "--hide-scrollbars"):
        options.add_argument(argument)
    options.add_experimental_option("prefs", {
        "download.default_directory": str(download_dir), "download.prompt_for_download": False})
    options.set_capability("goog:loggingPrefs", {"performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.execute_cdp_cmd("Page.setDownloadBehavior",
                           {"behavior": "allow", "downloadPath": str(download_dir)})
    return driver


FIND_VIEW = """
const model = Bokeh.documents[0].get_model_by_name(arguments[0]);
if (model == null) { throw new Error("no model named " + arguments[0]); }
const view = Bokeh.index.find_one(model);
"""


class PageDriver:
    """The page of one tab, worked through a WebDriver."""

    def __init__(self, driver, url: str, download_dir: str | Path):
        self.driver, self.url, self.download_dir = driver, url, Path(download_dir)

    def open(self, timeout: float = 60.0) -> int:
        """Load the page and wait for its first run; returns the run number."""
        self.driver.get(self.url)
        return self.wait_run(0, timeout)

    def script(self, code: str, *args):
        """Run JavaScript in the page."""
        return self.driver.execute_script(code, *args)

    def status(self) -> str:
        """The status line as shown (``Run 3: ...`` or ``Not run: ...``); '' before the page."""
        return self.script("""
            const doc = window.Bokeh && Bokeh.documents[0];
            const model = doc && doc.get_model_by_name("summary");
            const view = model && Bokeh.index.find_one(model);
            const root = view && (view.el.shadowRoot || view.el);
            const line = root && root.querySelector(".status");
            return line ? line.innerText : "";
        """) or ""

    def warnings(self) -> list[str]:
        """The warnings of the run on show, one per line, as the status area shows them."""
        text = self.script(FIND_VIEW + """
            const root = view.el.shadowRoot || view.el;
            const box = root.querySelector(".warnings");
            return box ? box.innerText : "";
        """, "summary") or ""
        return [line for line in text.splitlines() if line.strip()]

    def run_number(self) -> int:
        """Number of the run on show (0 before the first)."""
        found = re.search(r"Run (\d+):", self.status())
        return int(found.group(1)) if found else 0

    def wait_run(self, after: int, timeout: float = 30.0) -> int:
        """Wait for a run numbered above ``after``; returns its number."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            number = self.run_number()
            if number > after:
                return number
            time.sleep(0.02)
        raise TimeoutError(f"no run after {after}; status: {self.status()!r}")

    def wait_text(self, name: str, timeout: float = 30.0) -> str:
        """Wait until model ``name`` (a Div) shows text, and return it as the page shows it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            text = self.text(name)
            if text:
                return text
            time.sleep(0.02)
        raise TimeoutError(f"{name} stayed empty; status: {self.status()!r}")

    def text(self, name: str) -> str:
        """The text a Div shows (markup removed), '' when hidden or not made (a control's
        message is made when it first has one)."""
        return self.script("""
            const model = Bokeh.documents[0].get_model_by_name(arguments[0]);
            if (model == null || !model.visible) { return ""; }
            const view = Bokeh.index.find_one(model);
            const root = view.el.shadowRoot || view.el;
            return [...root.children].filter((e) => e.tagName != "STYLE")
                .map((e) => e.innerText).join(" ");
        """, name).strip()

    def element(self, name: str, part: str = "input_el"):
        """The DOM element of a widget (``input_el`` of a box or list, ``button_el``)."""
        return self.script(FIND_VIEW + "return view[arguments[1]];", name, part)

    def type_number(self, path: str, value) -> None:
        """Type ``value`` into the number box of scenario field ``path`` and press Enter."""
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.keys import Keys

        box = self.element(f"input:{path}")
        box.click()
        self.script("arguments[0].select();", box)  # what is typed replaces the old value
        ActionChains(self.driver).send_keys(str(value) + Keys.ENTER).perform()

    def choose(self, name: str, value: str) -> None:
        """Pick option ``value`` of the drop-down named ``name``.

        Found by its place among the model's options: an option given as ``(value,
        label)`` is drawn with its label as the element's value.
        """
        from selenium.webdriver.support.ui import Select

        index = self.script(FIND_VIEW + """
            return model.options.findIndex(
                (o) => (Array.isArray(o) ? o[0] : o) == arguments[1]);
        """, name, value)
        if index is None or index < 0:
            raise ValueError(f"{name} has no option {value!r}")
        Select(self.element(name)).select_by_index(index)

    def click(self, name: str) -> None:
        """Click the button named ``name``."""
        self.element(name, "button_el").click()

    def legend_entry(self, line: str, label: str):
        """The legend entry ``label`` of the plot that draws the line named ``line``."""
        return self.script(FIND_VIEW + """
            const legend = [...view.parent.renderer_views.values()]
                .find((v) => v.model.type == "Legend");
            const entry = legend.entries.find((e) => e.label == arguments[1]);
            if (entry == null) { throw new Error("no legend entry " + arguments[1]); }
            return entry.el;
        """, line, label)

    def wait_visible(self, name: str, visible: bool, timeout: float = 10.0) -> bool:
        """Wait until the model ``name`` (a line) is ``visible`` or not; returns its state."""
        deadline = time.monotonic() + timeout
        while True:
            shown = self.script("return Bokeh.documents[0].get_model_by_name(arguments[0])"
                                ".visible;", name)
            if shown == visible or time.monotonic() > deadline:
                return shown
            time.sleep(0.02)

    def column(self, source: str, column: str) -> list[float]:
        """One column of a plotted data source (``current`` or ``pinned``)."""
        return self.script("""
            const data = Bokeh.documents[0].get_model_by_name(arguments[0]).data;
            const values = data instanceof Map ? data.get(arguments[1]) : data[arguments[1]];
            return Array.from(values);
        """, source, column)

    def metrics(self, which: str = "now") -> dict[str, str]:
        """The metrics table as shown: ``{"rmse": "1.278", ...}`` for this run or ``pinned``."""
        return self.script(FIND_VIEW + """
            const root = view.el.shadowRoot || view.el;
            const out = {};
            for (const cell of root.querySelectorAll("td." + arguments[1])) {
                out[cell.dataset.metric] = cell.textContent;
            }
            return out;
        """, "summary", which)

    def value(self, path: str):
        """What the number box of ``path`` holds."""
        return self.script("return Bokeh.documents[0].get_model_by_name(arguments[0]).value;",
                           f"input:{path}")

    def wait_download(self, suffix: str, timeout: float = 30.0) -> Path:
        """Wait for a finished download whose name ends with ``suffix``; returns its path."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            done = [p for p in self.download_dir.glob(f"*{suffix}")]
            if done and not list(self.download_dir.glob("*.crdownload")):
                return max(done, key=lambda p: p.stat().st_mtime)
            time.sleep(0.05)
        raise TimeoutError(f"no *{suffix} downloaded into {self.download_dir}")

    def requested_hosts(self) -> set[str]:
        """Scheme and host of every request the page made (from Chromium's network log)."""
        hosts = set()
        for entry in self.driver.get_log("performance"):
            message = json.loads(entry["message"])["message"]
            if message["method"] == "Network.requestWillBeSent":
                url = message["params"]["request"]["url"]
            elif message["method"] == "Network.webSocketCreated":
                url = message["params"]["url"]
            else:
                continue
            parts = urlsplit(url)
            hosts.add(f"{parts.scheme}://{parts.netloc}" if parts.netloc else parts.scheme)
        return hosts


def clear_folder(folder: Path) -> None:
    """Remove the files of ``folder`` (a download folder a script made)."""
    for path in folder.iterdir():
        if path.is_file():
            path.unlink()
        else:
            shutil.rmtree(path)
