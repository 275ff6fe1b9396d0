"""The app's server as an office serves it: ``streamlit run app.py`` headless, on every
interface, with the repository's .streamlit/config.toml; it must open no connection to
any outside address (no usage statistics, no external-IP lookup)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("streamlit")

ROOT = Path(__file__).resolve().parents[1]
AUDIT = """
import os, sys
_log = os.environ["RECTIFY_NET_LOG"]
def _hook(event, args):
    if event == "socket.connect":
        entry = repr(args[1])
    elif event == "socket.getaddrinfo":
        entry = repr(args[0])
    else:
        return
    with open(_log, "a") as fh:
        fh.write(event + " " + entry + "\\n")
sys.addaudithook(_hook)
"""
LOCAL = ("127.", "'localhost'", "'::1'", "('::1'", "'0.0.0.0'", "None", "''")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _is_local(entry: str) -> bool:
    what = entry.split(" ", 1)[1]
    return what.startswith("('127.") or what.startswith(LOCAL) or what.startswith("'/")  # a unix socket path


def test_the_headless_server_makes_no_outbound_connection(tmp_path):
    (tmp_path / "sitecustomize.py").write_text(AUDIT)
    log = tmp_path / "net.log"
    port = _free_port()
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT), os.environ.get("PYTHONPATH", "")]),
        RECTIFY_NET_LOG=str(log),
        RECTIFY_APP_DATA=str(tmp_path / "data"),
    )
    cmd = [sys.executable, "-m", "streamlit", "run", "app.py", "--server.headless", "true", "--server.port", str(port)]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/_stcore/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            assert proc.poll() is None and time.monotonic() < deadline, "streamlit did not start"
            time.sleep(0.3)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert r.status == 200
        time.sleep(2.0)  # whatever start-up does in the background
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0]
    entries = log.read_text().splitlines() if log.exists() else []
    outside = [e for e in entries if not _is_local(e)]
    assert not outside, f"connections to outside addresses: {outside[:10]}"
    assert "External URL" not in out and "Deploy" not in out
