"""Starting a Rerun viewer process and probing viewer ports (no rerun import: the viewer
is the ``rerun`` executable, started detached)."""

from __future__ import annotations

import logging
import os
import re
import signal
import socket
import subprocess
import tempfile
import time

from rlpilot import viz as _v
from rlpilot.viz import DEFAULT_VIEWER_PORT

log = logging.getLogger(__name__)


def viewer_targets(spawn: bool, connect_url: str | None, save_path: str | None,
                   port: int = DEFAULT_VIEWER_PORT) -> tuple[list[str], list[str]]:
    """(the viewer URLs to stream to, the sinks' names): the spawned viewer's (one warning
    line, and none, where it cannot start) and ``connect_url`` (a warning if nothing listens
    there yet: the data is queued)."""
    names: list[str] = []
    urls: list[str] = []
    if spawn:
        exe = _v.rerun_executable()
        reason = _v.viewer_unavailable_reason(exe)
        if reason is None:
            reason = spawn_viewer(exe, port)
        if reason is None:
            urls.append(f"rerun+http://127.0.0.1:{port}/proxy")
            names.append(f"spawned viewer :{port}")
        else:
            others = [s for s, on in (("--rerun-connect", connect_url),
                                      ("--rerun-save", save_path)) if on]
            cont = (f"logging goes on to {' and '.join(others)}" if others
                    else "nothing will be logged")
            log.warning("--rerun-spawn: cannot start a Rerun viewer (%s); %s", reason, cont)
    if connect_url and connect_url not in urls:
        urls.append(connect_url)
        names.append(f"viewer {connect_url}")
        hp = host_port(connect_url)
        if hp is not None and not port_open(hp[1], hp[0]):
            log.warning("--rerun-connect: no Rerun viewer at %s yet; the data is queued "
                        "until one listens there", connect_url)
    return urls, names


def host_port(url: str) -> tuple[str, int] | None:
    """(host, port) of a viewer URL (default port :data:`DEFAULT_VIEWER_PORT`); None if malformed."""
    from urllib.parse import urlsplit

    try:
        u = urlsplit(url)
        return (u.hostname or "127.0.0.1", u.port or DEFAULT_VIEWER_PORT)
    except ValueError:
        return None


def port_open(port: int, host: str = "127.0.0.1", timeout_s: float = 0.2) -> bool:
    """True if something accepts TCP connections on ``host:port``."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def spawn_viewer(exe: str, port: int = DEFAULT_VIEWER_PORT, *, timeout_s: float = 15.0,
                 alive_s: float = 1.5) -> str | None:
    """Start a detached Rerun viewer listening on ``port``; None on success, else why not.

    A viewer already listening on the port is used as it is. The viewer binds its port
    before it opens its window, so success is: the port accepts connections and the process
    is still alive ``alive_s`` after starting (a viewer without a display dies at once).
    """
    if port_open(port):
        return None
    errf = tempfile.TemporaryFile()
    env = dict(os.environ, RERUN_APP_ONLY="true")
    try:
        proc = subprocess.Popen(
            [exe, "--port", str(port), "--expect-data-soon", "--hide-welcome-screen"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=errf, env=env,
            start_new_session=True)
    except OSError as exc:
        errf.close()
        return f"{type(exc).__name__}: {exc}"
    t0 = time.monotonic()
    reason: str | None = "the viewer did not listen on port %d within %.0f s" % (port, timeout_s)
    while time.monotonic() - t0 < timeout_s:
        rc = proc.poll()
        if rc is not None:
            errf.seek(0)
            lines = [ln for ln in errf.read().decode(errors="replace").splitlines()
                     if "Error" in ln or "error" in ln]
            detail = strip_ansi(lines[-1]).strip() if lines else "no message"
            reason = f"the viewer exited with code {rc}: {detail}"
            break
        if time.monotonic() - t0 >= alive_s and port_open(port):
            reason = None
            break
        time.sleep(0.05)
    if reason is not None:  # never leave a half-started viewer (or a wrapper's child) behind
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # its own session: the group is the viewer's
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait(timeout=5)
    errf.close()
    return reason


def strip_ansi(s: str) -> str:
    """``s`` without ANSI colour codes."""
    return re.sub(r"\x1b\[[0-9;]*m", "", s)
