"""`quadsitl sim --web` / `quadsitl view FILE --web`: the rerun web viewer, served on loopback, opened
in headless Chromium, shows the vehicle and the plots (not its loading screen)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from quadsitl.runtime.testing import SimProcess, free_udp_ports
from quadsitl.viz.web import WebViewer, WebViewerError

pytestmark = pytest.mark.network

CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  # loopback only: no name resolves (the viewer's page asks for a web font)
                  "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1"]
VIEWPORT = {"width": 1600, "height": 900}
URL = re.compile(r"web viewer: (http://\S+)")


def free_tcp_pair() -> int:
    """A port p with p and p + 1 free on 127.0.0.1 a moment ago."""
    import socket

    for _ in range(50):
        with socket.socket() as a:
            a.bind(("127.0.0.1", 0))
            p = a.getsockname()[1]
            if p < 65535:
                with socket.socket() as b:
                    try:
                        b.bind(("127.0.0.1", p + 1))
                        return p
                    except OSError:
                        continue
    raise RuntimeError("no two adjacent free TCP ports")


def _listening(port: int) -> list[str]:
    """The local addresses (hex, as /proc/net/tcp writes them) listening on port."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, hexport = local.rsplit(":", 1)
            if state == "0A" and int(hexport, 16) == port:
                found.append(addr)
    return found


# --- the browser ------------------------------------------------------------------------------

def _need(what: str, hint: str):
    if os.environ.get("CI") == "true":
        pytest.fail(f"{what} is missing on this CI machine: {hint} (.ci/run installs it)")
    pytest.skip(f"{what} is not installed: {hint}")


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    _need("chromium", "apt-get install -y chromium")


def _playwright():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need("playwright (python)", "pip install -e '.[test]'")
    return sync_playwright


def _loopback_only(route) -> None:
    from urllib.parse import urlparse

    host = urlparse(route.request.url).hostname
    if host in ("127.0.0.1", "localhost") or route.request.url.startswith(("data:", "blob:")):
        route.continue_()
    else:
        route.abort()


def _rgb(png: bytes) -> np.ndarray:
    import io

    import matplotlib.image as mpimg

    img = mpimg.imread(io.BytesIO(png), format="png")
    return (img[..., :3] * 255).astype(int)


def _near(img: np.ndarray, color, tol: int = 40) -> np.ndarray:
    return (np.abs(img - np.array(color)).max(axis=-1) <= tol)


def _bluish(img: np.ndarray) -> np.ndarray:
    """The responses' blue, also where a thin grey command line is drawn over it (antialiased)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (b >= 150) & (b - r >= 60) & (b - g >= 30)


def viewer_shows_data(png: bytes) -> tuple[bool, str]:
    """Does the screenshot show the layout with data? The 3D view (left column, top) must show
    the airframe's coloured rotors, each column of the Figure-1 grid (right, top half) a
    response line in the series blue."""
    from quadsitl.viz.geometry import rotor_colors

    img = _rgb(png)
    h, w, _ = img.shape
    view3d = img[int(0.05 * h) : int(0.36 * h), : int(0.38 * w)]
    rotors = sum(int(_near(view3d, c[:3]).sum()) for c in rotor_colors())
    figure1 = img[int(0.06 * h) : int(0.5 * h), int(0.41 * w) :]
    lines = [int(c.sum()) for c in np.array_split(_bluish(figure1), 3, axis=1)]
    # A hovering vehicle's responses lie under their commands and at the panels' edges: a few
    # dozen pixels a column, hundreds in all; the loading and welcome screens have none.
    ok = rotors >= 200 and min(lines) >= 50 and sum(lines) >= 300
    return ok, (f"rotor pixels in the 3D view {rotors} (want ≥ 200), response pixels per "
                f"Figure-1 column {lines} (want ≥ 50 each, ≥ 300 in all)")


def open_and_wait(url: str, shot: Path, timeout_s: float = 150.0) -> tuple[bool, str, list[bytes]]:
    """Load url in headless Chromium and take a screenshot every 3 s until the viewer shows data
    or timeout_s passes. Returns (shown, why, screenshots); the last one is written to shot."""
    return _open_until(url, shot, viewer_shows_data, timeout_s)


def _open_until(url: str, shot: Path, check, timeout_s: float = 150.0) -> tuple[bool, str, list[bytes]]:
    """open_and_wait with another check of the screenshot."""
    sync_playwright = _playwright()
    exe = _chromium()
    shots: list[bytes] = []
    ok, why = False, "no screenshot taken"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, headless=True, args=CHROMIUM_FLAGS,
                                    timeout=60_000)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.route("**/*", _loopback_only)
            page.goto(url, timeout=60_000, wait_until="load")
            shots.append(page.screenshot())  # the loading screen, for the checker's own test
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                page.wait_for_timeout(3000)
                shots.append(page.screenshot())
                ok, why = check(shots[-1])
                if ok:
                    break
        finally:
            browser.close()
    shot.write_bytes(shots[-1])
    return ok, why, shots


# --- tests ------------------------------------------------------------------------------------

def test_web_viewer_listens_on_loopback_only_and_refuses_a_busy_port():
    port = free_tcp_pair()
    with WebViewer(port) as web:
        assert web.url == (f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A"
                           f"{port + 1}%2Fproxy")
        assert web.warning() is None
        for p in (port, port + 1):
            assert _listening(p) == ["0100007F"], f"port {p} listens on {_listening(p)}"
        with pytest.raises(WebViewerError, match=f"port {port} on 127.0.0.1 is in use"):
            WebViewer(port)
    assert _listening(port) == [] and _listening(port + 1) == []


def test_a_viewer_on_every_interface_is_named_by_host_and_warned_about():
    import socket

    web = WebViewer.__new__(WebViewer)  # its addresses only: binding beyond loopback is not for tests
    web.host, web.port, web.grpc_port = "0.0.0.0", 9090, 9091
    name = socket.gethostname()
    assert web.url == f"http://{name}:9090/?url=rerun%2Bhttp%3A%2F%2F{name}%3A9091%2Fproxy"
    assert web.grpc_url == "rerun+http://127.0.0.1:9091/proxy"
    assert "listens on 0.0.0.0 (ports 9090, 9091)" in web.warning()


def test_the_viewer_stops_when_its_owner_dies_without_closing_it():
    port = free_tcp_pair()
    code = ("import os; from quadsitl.viz.web import WebViewer; w = WebViewer(%d); "
            "print(w.proc.pid, flush=True); os._exit(0)" % port)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    pid = int(out.stdout.split()[0])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and Path(f"/proc/{pid}").exists():
        time.sleep(0.1)
    alive = Path(f"/proc/{pid}").exists()
    if alive:  # the test's own leftover: stop it before failing
        os.kill(pid, 15)
    assert not alive and _listening(port) == []


def test_sim_web_without_a_free_port_says_so(tmp_path):
    port = free_tcp_pair()
    (udp,) = free_udp_ports(1)
    with WebViewer(port):
        out = subprocess.run([sys.executable, "-m", "quadsitl", "sim", "--web", str(port),
                              "--mavlink", f"udpin:127.0.0.1:{udp}", "--duration", "1"],
                             capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    assert f"quadsitl sim: --web: port {port} on 127.0.0.1 is in use" in out.stderr


def test_the_browser_gets_one_send_a_wall_clock_second():
    from quadsitl.runtime.cli import web_block

    assert web_block(100, 1) == 100 and web_block(100, 10) == 1000
    assert web_block(100, float("inf")) == 2000 and web_block(50, 0.1) == 20


def test_web_host_needs_web(capsys):
    from quadsitl.cli import main

    assert main(["sim", "--web-host", "0.0.0.0", "--duration", "0.1"]) == 2
    assert "--web-host needs --web" in capsys.readouterr().err


@pytest.mark.clients
def test_sim_web_shows_the_vehicle_and_the_plots_in_headless_chromium(tmp_path):
    port = free_tcp_pair()
    (udp,) = free_udp_ports(1)
    with SimProcess("--web", str(port), "--start-altitude", "5",
                    "--mavlink", f"udpin:127.0.0.1:{udp}") as sim:
        banner = sim.wait_banner(timeout=120)
        m = URL.search(banner)
        assert m, f"no web viewer URL in the banner:\n{banner}"
        url = m.group(1)
        assert url.startswith(f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A")
        ok, why, shots = open_and_wait(url, tmp_path / "viewer.png")
        sim.stop()
    assert ok, f"the viewer did not show the vehicle and the plots: {why}; see {tmp_path / 'viewer.png'}"
    # The checker itself: the loading screen the page first shows does not pass.
    first_ok, first_why = viewer_shows_data(shots[0])
    assert not first_ok, f"the loading screen passed the check: {first_why}"


@pytest.mark.clients
def test_the_checker_fails_on_the_viewer_without_data(tmp_path):
    port = free_tcp_pair()
    with WebViewer(port) as web:  # the viewer with a recording that never comes
        ok, why, _ = open_and_wait(web.url, tmp_path / "empty.png", timeout_s=20)
    assert not ok, f"an empty viewer passed the check: {why}"


def map_shows_plan(png: bytes) -> tuple[bool, str]:
    """Does the map view (left column, middle) show the mission's waypoints and the fence?"""
    from quadsitl.viz import plan as plan_mod

    img = _rgb(png)
    h, w, _ = img.shape
    view = img[int(0.40 * h) : int(0.63 * h), : int(0.38 * w)]
    wp, fence = int(_near(view, plan_mod.WAYPOINT).sum()), int(_near(view, plan_mod.FENCE_IN).sum())
    return wp >= 30 and fence >= 100, f"waypoint pixels in the map {wp} (want ≥ 30), fence pixels {fence} (want ≥ 100)"


def _line_with(proc: subprocess.Popen, text: str, timeout_s: float) -> str:
    """The first stdout line of proc containing text, read in a thread so the wait is bounded."""
    import queue
    import threading

    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            if proc.poll() is not None:
                raise RuntimeError(f"exited early: {proc.stderr.read()}") from None
            continue
        if text in line:
            return line
    raise TimeoutError(f"no line with {text!r} within {timeout_s:g} s")


@pytest.mark.clients
def test_view_web_serves_a_tlog_with_its_map_in_headless_chromium(tmp_path):
    from test_viz_map import _tlog

    log = _tlog(tmp_path / "flight.tlog")
    port = free_tcp_pair()
    proc = subprocess.Popen([sys.executable, "-m", "quadsitl", "view", str(log), "--web", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        m = URL.search(_line_with(proc, "web viewer:", 120))
        assert m, "no web viewer URL printed"
        shot = tmp_path / "view.png"
        ok, why, shots = _open_until(m.group(1), shot, map_shows_plan)
    finally:
        proc.terminate()
        rc = proc.wait(20)
    assert ok, f"the map did not show the mission and the fence: {why}; see {shot}"
    assert not map_shows_plan(shots[0])[0], "the loading screen passed the map check"
    assert rc == 0 and _listening(port) == [] and _listening(port + 1) == []
