"""Helpers shared by the end-to-end tests: run ``rlpilot`` verbs as real processes on
loopback and make sure every one of them is stopped."""

from __future__ import annotations

import math
import os
import pty
import re
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

from rlpilot.demo import stop_process
from rlpilot.evaluate import run_scenario, simulate
from rlpilot.link.codec import Decoder
from rlpilot.link.gcs import GroundStation
from rlpilot.link.messages import AttitudeTarget, Heartbeat, ServoOutputRaw, StatusText, quaternion_pitch

def run_long(*args, **kwargs):
    """``rlpilot.evaluate.run_scenario`` for the longitudinal model."""
    return run_scenario(*args, model="longitudinal", **kwargs)


def simulate_long(*args, **kwargs):
    """``rlpilot.evaluate.simulate`` for the longitudinal model."""
    return simulate(*args, model="longitudinal", **kwargs)


#: the rlpilot CLI in a child interpreter (the venv's, whatever the PATH)
RL = [sys.executable, "-c", "import sys; from rlpilot.cli import main; sys.exit(main())"]


def free_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Procs:
    """Starts processes with their output in log files; stops them all at the end."""

    def __init__(self, tmp: Path, env: dict[str, str] | None = None):
        self.tmp = tmp
        self.env = env if env is not None else dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs: list[subprocess.Popen] = []

    def start(self, name: str, *args: str, cmd: list[str] | None = None) -> subprocess.Popen:
        log = self.tmp / f"{name}.log"
        with open(log, "w") as f:
            p = subprocess.Popen((cmd or RL) + list(args), stdout=f, stderr=subprocess.STDOUT,
                                 env=self.env)
        p.log = log  # type: ignore[attr-defined]
        self.procs.append(p)
        return p

    def stop(self, p: subprocess.Popen, timeout: float = 10.0) -> int:
        """SIGTERM, wait, SIGKILL: the exit code."""
        return stop_process(p, timeout)

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait(5)

    def logs(self) -> str:
        return "\n".join(f"--- {p.log.name}\n{p.log.read_text(errors='replace')[-3000:]}"
                         for p in self.procs)


# ------------------------------------------------------------------ flying the processes
ENV = dict(os.environ, PYTHONUNBUFFERED="1")
BAR_SSE_DEG = 0.05


def gcs_url(g: GroundStation) -> str:
    return f"udpout:127.0.0.1:{g.link.endpoint.local[1]}"


def start_autopilot(procs: Procs, gs: GroundStation | None, *args: str, name: str = "autopilot",
                    sim_port: int | None = None, wait: bool = True) -> tuple[subprocess.Popen, int]:
    sim_port = sim_port or free_port()
    extra = ["--gcs", gcs_url(gs)] if gs is not None and "--gcs" not in args else []
    p = procs.start(name, "autopilot", "--sim", f"udpin:127.0.0.1:{sim_port}", *extra, *args,
                    "--run-time-s", "120")
    if wait and gs is not None:
        deadline = time.monotonic() + 30
        while gs.heartbeat is None:
            assert p.poll() is None, f"autopilot exited: {p.log.read_text()}"
            assert time.monotonic() < deadline, "no heartbeat from the autopilot"
            gs.poll(0.2)
    return p, sim_port


def wait_for(gs: GroundStation, pred, timeout: float = 5.0, what: str = "message"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for m in gs.poll(deadline - time.monotonic()):
            if pred(m):
                return m
    raise AssertionError(f"expected {what} within {timeout} s, got none")


def statustext(gs, start: str, timeout: float = 5.0) -> StatusText:
    return wait_for(gs, lambda m: type(m) is StatusText and m.text.startswith(start), timeout,
                    f"STATUSTEXT {start!r}")


def heartbeat(gs, timeout: float = 3.0) -> Heartbeat:
    return wait_for(gs, lambda m: type(m) is Heartbeat, timeout, "HEARTBEAT")


def target_deg(gs, timeout: float = 2.0) -> float:
    m = wait_for(gs, lambda m: type(m) is AttitudeTarget, timeout, "ATTITUDE_TARGET")
    return math.degrees(quaternion_pitch(m.q))


def sitl(procs: Procs, name: str, sim_port: int, *args: str, tmp: Path) -> subprocess.Popen:
    return procs.start(name, "sitl", "--autopilot", f"udpout:127.0.0.1:{sim_port}", "--trace",
                       str(tmp / f"{name}.npz"), "--stats", str(tmp / f"{name}.json"), "--status-s", "1",
                       *args)


def finish(p: subprocess.Popen, timeout: float = 60.0) -> int:
    try:
        return p.wait(timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(5)
        raise AssertionError(f"process did not finish in {timeout} s: {p.log.read_text()[-2000:]}")


def local_port_of_sitl(log: Path, timeout: float = 20.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = log.read_text(errors="replace")
        if "(local 127.0.0.1:" in text:
            return int(text.split("(local 127.0.0.1:", 1)[1].split(")", 1)[0])
        time.sleep(0.05)
    raise AssertionError("sitl did not log its local port")


def latest_target_deg(gs: GroundStation, listen_s: float = 0.35) -> float:
    """The active target [deg] as the last ATTITUDE_TARGET heard over ``listen_s`` says
    (the 10 Hz stream: queued older ones are read and passed over)."""
    last = None
    deadline = time.monotonic() + listen_s
    while time.monotonic() < deadline or last is None:
        for m in gs.poll(max(0.0, deadline - time.monotonic()) or 0.2):
            if type(m) is AttitudeTarget:
                last = m
        if last is None and time.monotonic() > deadline + 3.0:
            raise AssertionError("expected an ATTITUDE_TARGET, got none")
    return math.degrees(quaternion_pitch(last.q))


class MavProxy:
    """MAVProxy on a pseudo-terminal: ``send`` a command line, ``expect`` its output."""

    def __init__(self, procs, master_port: int, tmp: Path, scheme: str = "udpin",
                 modules: str = "param,mode,arm,cmdlong,signing"):
        exe = Path(sys.executable).parent / "mavproxy.py"
        assert exe.exists(), "expected mavproxy.py next to the interpreter (pip install -r requirements.txt)"
        self.fd, slave = pty.openpty()
        log = tmp / "mavproxy.log"
        self.log = open(log, "wb")
        self.proc = subprocess.Popen([sys.executable, str(exe), "--master", f"{scheme}:127.0.0.1:{master_port}",
                                      "--no-state", "--state-basedir", str(tmp), "--default-modules",
                                      modules], stdin=slave, stdout=slave,
                                     stderr=slave, close_fds=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        self.proc.log = log
        procs.procs.append(self.proc)
        os.close(slave)
        self.out = ""
        self.seen = 0

    def send(self, line: str) -> None:
        os.write(self.fd, (line + "\n").encode())

    def expect(self, pattern: str, timeout: float = 15.0) -> re.Match:
        """The first match of ``pattern`` in the output after the previous match."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            m = rx.search(self.out, self.seen)
            if m:
                self.seen = m.end()
                return m
            left = deadline - time.monotonic()
            assert left > 0, f"MAVProxy never printed {pattern!r}; it printed:\n{self.out[-3000:]}"
            self._read_some(min(left, 0.2))

    def _read_some(self, timeout_s: float) -> None:
        """What MAVProxy printed within ``timeout_s``, appended to ``out`` and the log."""
        r, _, _ = select.select([self.fd], [], [], timeout_s)
        if r:
            try:
                data = os.read(self.fd, 65536)
            except OSError:
                data = b""
            self.log.write(data)
            self.out += data.decode("utf-8", "replace")

    def show_until(self, name: str, pattern: str, want: float, timeout: float = 5.0) -> float:
        """``param show NAME`` until it prints ``want`` (or the deadline), the last value shown.

        MAVProxy applies a PARAM_VALUE on its link thread, while ``param show`` runs on its
        command thread, so a show right after the vehicle announced a new value may print the
        old one; a pilot would show it again."""
        deadline = time.monotonic() + timeout
        while True:
            self.send(f"param show {name}")
            value = float(self.expect(pattern).group(1))
            if abs(value - want) < 1e-6 or time.monotonic() > deadline:
                return value
            time.sleep(0.2)

    def read_for(self, seconds: float) -> str:
        """Everything MAVProxy prints over the next ``seconds`` (kept in ``out``)."""
        start = len(self.out)
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self._read_some(min(left, 0.2))
        return self.out[start:]

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(5)
        os.close(self.fd)
        self.log.close()


def sim_socket(timeout_s: float = 0.5) -> socket.socket:
    """A UDP socket on loopback that plays a simulator (or a spoofer) by hand."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(timeout_s)
    return s


def servo_reply(sock: socket.socket, timeout: float = 0.5):
    """The next SERVO_OUTPUT_RAW the autopilot sends to ``sock`` (None if none comes)."""
    dec = Decoder()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            data, _ = sock.recvfrom(65536)
        except OSError:
            continue
        for m in dec.decode(data):
            if type(m) is ServoOutputRaw:
                return m
    return None
