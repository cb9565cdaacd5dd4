"""A throw-away PostgreSQL server for the tests: initdb into a fresh directory, pg_ctl start
on an ephemeral loopback port (socket in the same directory), createdb, and always
``pg_ctl stop -m immediate`` at the end.

The binaries are Debian's (``/usr/lib/postgresql/<version>/bin``, found by a glob) or on the
PATH. initdb refuses to run as root: as root the server runs as the ``postgres`` system
user (the Debian package creates it), with the directory handed to it.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path


def pg_bin() -> Path | None:
    """The newest Debian PostgreSQL bin directory holding initdb, else initdb's on the PATH."""
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"),
                   key=lambda p: [int(x) if x.isdigit() else 0 for x in Path(p).parts[-3].split(".")])
    if found:
        return Path(found[-1]).parent
    on_path = shutil.which("initdb")
    return Path(on_path).parent if on_path else None


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PgServer:
    """``with PgServer() as pg: pg.url`` — a running server with database ``db``."""

    def __init__(self, db: str = "tune") -> None:
        self.bin = pg_bin()
        if self.bin is None:
            raise RuntimeError("PostgreSQL server binaries not found (no /usr/lib/postgresql/*/bin/initdb, no "
                               "initdb on the PATH): apt-get install -y postgresql (.ci/run does this)")
        self.db = db
        self.root = Path(tempfile.mkdtemp(prefix="rlpilot-pg-"))  # not under pytest's root-only tmp
        self.data, self.log = self.root / "data", self.root / "server.log"
        self.user: str | None = None
        if os.geteuid() == 0:
            try:
                pw = pwd.getpwnam("postgres")
            except KeyError:
                raise RuntimeError("running as root, and initdb refuses root: expected the 'postgres' "
                                   "system user (created by Debian's postgresql package)") from None
            os.chown(self.root, pw.pw_uid, pw.pw_gid)
            self.user = "postgres"
        self.port = 0
        self.started = False

    def run(self, *cmd: str, timeout: float = 60) -> subprocess.CompletedProcess:
        prefix = ["runuser", "-u", self.user, "--"] if self.user else []
        r = subprocess.run(prefix + [str(self.bin / cmd[0]), *cmd[1:]], capture_output=True, text=True,
                           timeout=timeout, cwd=self.root)
        if r.returncode != 0:
            log = self.log.read_text(errors="replace")[-2000:] if self.log.is_file() else ""
            raise RuntimeError(f"{cmd[0]} failed ({r.returncode}): {r.stderr.strip()[-2000:]}\n{log}")
        return r

    def start(self) -> "PgServer":
        self.run("initdb", "-D", str(self.data), "-A", "trust", "-U", "postgres", "-E", "UTF8",
                 "--locale=C", "--no-sync")
        for attempt in range(3):  # the port was free a moment ago; another process may take it
            self.port = free_tcp_port()
            opts = (f"-c listen_addresses=127.0.0.1 -p {self.port} -k {self.root} -c fsync=off "
                    f"-c synchronous_commit=off -c full_page_writes=off -c max_connections=50")
            try:
                self.run("pg_ctl", "-D", str(self.data), "-l", str(self.log), "-o", opts, "-w", "-t", "60", "start")
                self.started = True
                break
            except RuntimeError:
                if attempt == 2:
                    raise
        self.run("createdb", "-h", "127.0.0.1", "-p", str(self.port), "-U", "postgres", self.db)
        return self

    @property
    def url(self) -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/{self.db}"

    def stop(self) -> None:
        try:
            if self.started or (self.data / "postmaster.pid").is_file():
                self.run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
            self.started = False
        finally:
            shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> "PgServer":
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()
