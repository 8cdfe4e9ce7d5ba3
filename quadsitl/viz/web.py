"""The rerun web viewer served to a browser: `quadsitl sim --web` and `quadsitl view FILE --web`.

`WebViewer` starts the viewer that ships with rerun-sdk as `rerun --serve-web`: one process that
serves the viewer's page on PORT and a gRPC proxy on PORT + 1, which the recording is streamed to
and which keeps it (up to rerun's memory limit) for browsers that connect later. It is bound to one
address, 127.0.0.1 unless asked otherwise: the SDK's in-process `rr.serve_web_viewer` binds every
interface, and a simulator on a shared machine must not offer itself to the network by default.

`url` opens the viewer with the recording; every wait here is bounded.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from urllib.parse import quote

from quadsitl.viz.rerun_log import _reachable, _viewer_executable

DEFAULT_WEB_PORT = 9090
LOOPBACK = "127.0.0.1"
_ANY = ("0.0.0.0", "::", "")


class WebViewerError(RuntimeError):
    pass


def is_loopback(host: str) -> bool:
    return host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")


def _port_free(host: str, port: int) -> bool:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a server binds: TIME_WAIT is free
        try:
            s.bind((host, port))
            return True
        except OSError:
            return False


class WebViewer:
    """`rerun --serve-web` on host: the page on port, the data on port + 1; use as a context
    manager or call close(). Raises WebViewerError with a clear message if it cannot start."""

    def __init__(self, port: int = DEFAULT_WEB_PORT, host: str = LOOPBACK,
                 timeout_s: float = 20.0) -> None:
        if not 1 <= port <= 65534:
            raise WebViewerError(f"--web: port {port} is not in 1..65534 (the data uses port + 1)")
        self.host, self.port, self.grpc_port = host, int(port), int(port) + 1
        for p in (self.port, self.grpc_port):
            if not _port_free(host or "0.0.0.0", p):
                raise WebViewerError(f"--web: port {p} on {host} is in use "
                                     f"(the viewer needs {self.port} and {self.grpc_port}); "
                                     "choose another with --web PORT")
        exe = _viewer_binary()
        if exe is None:
            raise WebViewerError("--web: the `rerun` executable of rerun-sdk is not found")
        cmd = [exe, "--serve-web", "--bind", host, "--port", str(self.grpc_port),
               "--web-viewer-port", str(self.port)]
        if not is_loopback(host):  # the page's origin must be allowed to read the data
            cmd += ["--cors-allow-origin", f"http://{self.public_host}:{self.port}"]
        self._log = tempfile.TemporaryFile()
        # Its own process group: the `rerun` script runs the binary as a child, and close() must
        # stop both. On Linux it also stops when this process dies without closing it.
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True,
                                     preexec_fn=_die_with_parent if sys.platform == "linux" else None)
        try:
            self._wait_listening(timeout_s)
        except WebViewerError:
            self.close()
            raise

    def _wait_listening(self, timeout_s: float) -> None:
        near = LOOPBACK if host_is_any(self.host) else self.host
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise WebViewerError(f"--web: the rerun web viewer exited: {self.output()}")
            if _reachable(near, self.port, 0.2) and _reachable(near, self.grpc_port, 0.2):
                return
            time.sleep(0.1)
        raise WebViewerError(f"--web: the rerun web viewer did not listen within {timeout_s:g} s")

    def output(self) -> str:
        """What the rerun process printed (its last lines)."""
        self._log.seek(0)
        return " | ".join(self._log.read().decode(errors="replace").strip().splitlines()[-3:])

    def running(self) -> bool:
        return self.proc.poll() is None

    @property
    def public_host(self) -> str:
        """The address a browser uses: the bound one, or this machine's name when bound to all."""
        return socket.gethostname() if host_is_any(self.host) else self.host

    @property
    def grpc_url(self) -> str:
        """Where this process streams the recording to."""
        near = LOOPBACK if host_is_any(self.host) else self.host
        return f"rerun+http://{_bracket(near)}:{self.grpc_port}/proxy"

    @property
    def data_url(self) -> str:
        """The recording, as the browser reaches it."""
        return f"rerun+http://{_bracket(self.public_host)}:{self.grpc_port}/proxy"

    @property
    def url(self) -> str:
        """The page that opens the viewer with the recording."""
        return f"http://{_bracket(self.public_host)}:{self.port}/?url={quote(self.data_url, safe='')}"

    def warning(self) -> str | None:
        """What to say when the viewer is reachable from other machines."""
        if is_loopback(self.host):
            return None
        return (f"quadsitl: warning: the web viewer listens on {self.host or 'every address'} "
                f"(ports {self.port}, {self.grpc_port}): anyone who can reach them sees the flight")

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the rerun process (bounded wait; killed if it does not stop)."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout_s)
                break
            except subprocess.TimeoutExpired:
                continue
        self._log.close()

    def __enter__(self) -> WebViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the parent dies (prctl PR_SET_PDEATHSIG)."""
    import ctypes

    ctypes.CDLL(None).prctl(1, signal.SIGTERM)


def _viewer_binary() -> str | None:
    """The viewer binary that rerun-sdk ships (in rerun_cli), else the `rerun` script."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        binary = os.path.join(os.path.dirname(spec.origin), "rerun")
        if os.access(binary, os.X_OK):
            return binary
    return _viewer_executable()


def host_is_any(host: str) -> bool:
    return host in _ANY


def _bracket(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def add_web_options(parser) -> None:
    """`--web [PORT]` and `--web-host ADDR`, the same for sim and view."""
    parser.add_argument("--web", nargs="?", type=int, const=DEFAULT_WEB_PORT, default=None,
                        metavar="PORT",
                        help=f"serve the rerun web viewer with the live recording: the page on PORT "
                             f"(default {DEFAULT_WEB_PORT}), the data on PORT + 1; prints the URL")
    parser.add_argument("--web-host", default=LOOPBACK, metavar="ADDR",
                        help="the address --web listens on (default 127.0.0.1, this machine only; "
                             "0.0.0.0 for every interface, with a warning)")
