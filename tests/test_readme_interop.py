"""Every command and snippet of the Gymnasium and FMI page (docs/interop.md) runs as written."""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "interop.md"


def section_blocks() -> list[tuple[str, str]]:
    text = PAGE.read_text(encoding="utf-8")
    return re.findall(r"```(sh|python)\n(.*?)```", text, flags=re.S)


def test_the_section_has_its_commands_and_snippets():
    kinds = [kind for kind, _ in section_blocks()]
    assert kinds.count("python") == 3 and kinds.count("sh") == 3


def test_the_interop_page_runs_as_written(tmp_path):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}
    for kind, code in section_blocks():
        if kind == "python":
            done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                                  capture_output=True, text=True, timeout=600)
            assert done.returncode == 0, done.stderr
            continue
        for line in code.splitlines():
            if not line.strip() or line.startswith(("#", "pip install")):
                continue  # installing is what made this test's environment
            command = re.sub(r"^python ", f"{sys.executable} ", line)
            done = subprocess.run(command, shell=True, cwd=tmp_path, env=env,
                                  capture_output=True, text=True, timeout=600)
            assert done.returncode == 0, f"{line}\n{done.stderr}"
    assert (tmp_path / "knee.fmu").is_file()
