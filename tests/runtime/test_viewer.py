"""The live viewer process: the web viewer serves its page and takes a live stream."""

from __future__ import annotations

import os
import socket
import subprocess
import urllib.request
from pathlib import Path

import pytest
import rerun as rr

from screwrail.runtime.viewer import (
    ViewerAddress,
    ViewerError,
    ViewerProcess,
    rerun_binary,
    viewer_command,
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def private_rerun_env(tmp_path: Path) -> dict[str, str]:
    """An environment whose Rerun configuration lives in `tmp_path` (analytics off there)."""
    return dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "config"),
                XDG_DATA_HOME=str(tmp_path / "data"))


def test_urls_name_the_grpc_proxy_and_the_page() -> None:
    a = ViewerAddress(web_port=9191, grpc_port=9877)
    assert a.grpc_url == "rerun+http://127.0.0.1:9877/proxy"
    assert a.web_url == "http://127.0.0.1:9191/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9877%2Fproxy"
    cmd = viewer_command("web", a, "rerun")
    assert cmd[:2] == ["rerun", "--serve-web"]
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    with pytest.raises(ViewerError, match="choose one of"):
        viewer_command("none", a, "rerun")


def test_web_viewer_serves_its_page_and_accepts_a_stream(tmp_path: Path) -> None:
    env = private_rerun_env(tmp_path)
    subprocess.run([rerun_binary(), "analytics", "disable"], env=env, check=True,
                   capture_output=True, timeout=60)
    address = ViewerAddress(web_port=_free_port(), grpc_port=_free_port())
    viewer = ViewerProcess("web", address, env=env)
    viewer.start()
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{address.web_port}/", timeout=30) as r:
            assert r.status == 200
            assert b"<html" in r.read(4096).lower()
        stream = rr.RecordingStream("screwrail-test")
        stream.set_sinks(rr.GrpcSink(address.grpc_url))
        stream.log("probe", rr.Points3D([[0.0, 0.0, 0.0]]))
        stream.flush()
        stream.disconnect()
        assert viewer.proc is not None and viewer.proc.poll() is None
    finally:
        viewer.stop()
    assert viewer.proc is not None and viewer.proc.poll() is not None


def test_native_viewer_without_a_display_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ViewerError, match="needs a display"):
        ViewerProcess("native").start()
