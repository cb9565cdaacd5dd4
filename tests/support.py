"""Helpers shared by the end-to-end tests: run ``rlpilot`` verbs as real processes on
loopback and make sure every one of them is stopped."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

from rlpilot.demo import stop_process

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
