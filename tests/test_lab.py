"""`make lab` starts JupyterLab on the notebooks with the project's kernel, also as root."""

import json
import os
import re
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from vfilc.book.reproduce import source_notebooks

ROOT = Path(__file__).resolve().parent.parent


def test_allow_root_is_added_only_for_root():
    done = subprocess.run(["make", "-n", "-s", "lab"], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert ("--allow-root" in done.stdout) == (os.geteuid() == 0)


@pytest.mark.slow
def test_make_lab_starts_and_serves_the_notebooks_and_the_kernel(tmp_path):
    log = tmp_path / "lab.log"
    with log.open("w") as fh:
        proc = subprocess.Popen(
            ["make", "-s", "lab", "LAB_ARGS=--no-browser --port=18990 --ServerApp.port_retries=50"],
            cwd=ROOT,
            stdout=fh,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        url = None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and url is None and proc.poll() is None:
            time.sleep(1)
            m = re.search(r"(http://127\.0\.0\.1:\d+)/lab\?token=(\w+)", log.read_text())
            url = m and m.groups()
        assert url, f"JupyterLab did not start:\n{log.read_text()[-3000:]}"
        base, token = url
        get = lambda path: json.load(urllib.request.urlopen(f"{base}{path}?token={token}"))  # noqa: E731
        assert "vfilc" in get("/api/kernelspecs")["kernelspecs"]
        names = {c["name"] for c in get("/api/contents")["content"]}
        assert {p.name for p in source_notebooks()} <= names
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=60)
