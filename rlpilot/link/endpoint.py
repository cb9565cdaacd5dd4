"""UDP endpoints: ``udpin:HOST:PORT`` (listen there, answer whoever talks) and
``udpout:HOST:PORT`` (send there from an ephemeral port, and answer whoever talks).

Every receive has a timeout: :meth:`UdpEndpoint.recv` returns ``None`` when it expires,
:meth:`UdpEndpoint.recv_nowait` when nothing is queued. Socket errors on send or
receive are counted, never raised, so a flood or an unreachable peer cannot stop a
process. Opening an endpoint is the one place that raises (:class:`LinkError`, one line).

:class:`Link` bundles an endpoint with an :class:`~rlpilot.link.codec.Encoder` and a
:class:`~rlpilot.link.codec.Decoder` for convenience (GCS helper, tests, simulator).
"""

from __future__ import annotations

import logging
import os
import select
import socket
import time
from dataclasses import dataclass

from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.messages import LinkError, Message
from rlpilot.link.peers import MAX_PEERS, PEER_EXPIRY_S, PeerTable  # noqa: F401 (the limits, re-exported)
from rlpilot.link.signing import Signing

log = logging.getLogger(__name__)

SCHEMES = ("udpin", "udpout")
URL_HELP = "udpin:HOST:PORT or udpout:HOST:PORT (e.g. udpin:127.0.0.1:14560)"
RCVBUF_BYTES = 8 << 20  # a burst of ~10k datagrams waits in the kernel, not on the floor
SPIN_S = 0.0003


def spin_budget_s() -> float:
    """How long a lockstep process busy-waits for the answer it knows is coming before it
    sleeps in ``poll``: :data:`SPIN_S` where it may run on more than one CPU, else 0.

    The lockstep link is a ping-pong of two processes. Waking a sleeping process on
    another core costs ~20 µs per hop on a small VM (an inter-processor interrupt), twice a
    frame; a bounded spin of 0.3 ms catches the answer awake (measured: lockstep 2×
    faster). On one CPU a spin would only delay the other process, so there is none.
    """
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return SPIN_S if n > 1 else 0.0


class Spinner:
    """A bounded busy-wait that backs off when it does not pay.

    Each :meth:`recv` spins up to ``budget_s`` for a datagram. A spin that ends empty
    means the peer did not run meanwhile (the cores are busy elsewhere, or the peer is
    paced: real time), and spinning would only take the core it needs: the next
    2, 4, 8 … 1024 waits do not spin, then one tries again. A spin that catches its
    datagram resets the back-off. With a budget of 0 it never spins."""

    MAX_SKIP = 1024

    def __init__(self, budget_s: float):
        self.budget_s = budget_s
        self.skip = 0
        self.misses = 0

    def recv(self, ep: "UdpEndpoint") -> tuple[bytes, Address] | None:
        if self.budget_s <= 0:
            return ep.recv_nowait()
        if self.skip > 0:
            self.skip -= 1
            return ep.recv_nowait()
        got = ep.recv_spin(self.budget_s)
        if got is None:
            self.misses += 1
            self.skip = min(1 << min(self.misses, 10), self.MAX_SKIP)
        else:
            self.misses = 0
        return got

Address = tuple[str, int]


@dataclass(frozen=True)
class LinkUrl:
    scheme: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"

    @property
    def listens(self) -> bool:
        return self.scheme == "udpin"


def parse_url(text: str) -> LinkUrl:
    """Parse ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` (``udp:`` means ``udpin:``)."""
    parts = str(text).split(":")
    if len(parts) != 3:
        raise LinkError(f"expected a link URL like {URL_HELP}, got {text!r}")
    scheme, host, port_s = parts
    scheme = {"udp": "udpin"}.get(scheme, scheme)
    if scheme not in SCHEMES:
        raise LinkError(f"expected a link URL scheme in {SCHEMES}, got {parts[0]!r} in {text!r}")
    if not host:
        raise LinkError(f"expected a host in {text!r} (like {URL_HELP})")
    try:
        port = int(port_s)
    except ValueError:
        raise LinkError(f"expected a port number 0..65535 in {text!r}, got {port_s!r}") from None
    lo = 0 if scheme == "udpin" else 1
    if not (lo <= port <= 65535):
        raise LinkError(f"expected a port number {lo}..65535 in {text!r}, got {port}")
    return LinkUrl(scheme, host, port)


def _resolve(url: LinkUrl) -> Address:
    try:
        info = socket.getaddrinfo(url.host, url.port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise LinkError(f"cannot resolve host {url.host!r} in {url}: {exc}") from None
    return info[0][4][:2]


def set_receive_buffer(sock: socket.socket, nbytes: int) -> int:
    """Ask for an ``nbytes`` receive buffer (beyond ``net.core.rmem_max`` where the
    process may: SO_RCVBUFFORCE needs CAP_NET_ADMIN); returns what the kernel granted."""
    force = getattr(socket, "SO_RCVBUFFORCE", None)
    for opt in ((force,) if force is not None else ()) + (socket.SO_RCVBUF,):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, nbytes)
            break
        except OSError:
            continue
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


class UdpEndpoint:
    """One non-blocking UDP socket with a peer list (:mod:`rlpilot.link.peers`).

    Stream peers (:meth:`peers`, where :meth:`send_all` sends): the ``udpout`` target
    (always), plus up to ``MAX_PEERS`` proven addresses a valid message came from (call
    :meth:`note_peer`), first come first served, forgotten after ``PEER_EXPIRY_S`` of
    silence. ``guarded`` (ground-station ports): proof is a signed frame or a HEARTBEAT
    stream, and :meth:`sendto` paces what goes to an unproven address by its credit.
    """

    def __init__(self, url: LinkUrl | str, rcvbuf_bytes: int = RCVBUF_BYTES, guarded: bool = False):
        self.url = parse_url(url) if isinstance(url, str) else url
        addr = _resolve(self.url)
        self.target: Address | None = None if self.url.listens else addr
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.rcvbuf_bytes = set_receive_buffer(self.sock, rcvbuf_bytes)
        if self.url.listens:
            bind_to = addr
        else:
            bind_to = ("127.0.0.1" if addr[0].startswith("127.") else "0.0.0.0", 0)
        try:
            self.sock.bind(bind_to)
        except OSError as exc:
            self.sock.close()
            what = "listen on" if self.url.listens else "open a socket for"
            raise LinkError(f"cannot {what} {self.url}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.local: Address = self.sock.getsockname()[:2]
        self.peer_table = PeerTable(guarded)
        self.tx_errors = 0
        self.rx_errors = 0
        self.tx_datagrams = 0

    # -- identity
    def fileno(self) -> int:
        return self.sock.fileno()

    def __repr__(self) -> str:
        return f"UdpEndpoint({self.url}, local={self.local[0]}:{self.local[1]})"

    # -- receive (always bounded)
    def recv_nowait(self) -> tuple[bytes, Address] | None:
        try:
            data, addr = self.sock.recvfrom(65536)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            self.rx_errors += 1
            return None
        return data, addr[:2]

    def recv_spin(self, spin_s: float) -> tuple[bytes, Address] | None:
        """The next datagram, busy-waiting at most ``spin_s`` seconds for it (no sleep)."""
        got = self.recv_nowait()
        if got is not None or spin_s <= 0:
            return got
        end = time.monotonic() + spin_s
        recv_nowait = self.recv_nowait
        while got is None and time.monotonic() < end:
            got = recv_nowait()
        return got

    def recv(self, timeout_s: float) -> tuple[bytes, Address] | None:
        """The next datagram, or ``None`` after ``timeout_s`` seconds."""
        got = self.recv_nowait()
        if got is not None or timeout_s <= 0:
            return got
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            try:
                ready, _, _ = select.select([self.sock], [], [], remaining)
            except InterruptedError:  # pragma: no cover
                continue
            if ready:
                got = self.recv_nowait()
                if got is not None:
                    return got

    # -- peers and send
    @property
    def guarded(self) -> bool:
        return self.peer_table.guarded

    @guarded.setter
    def guarded(self, on: bool) -> None:
        self.peer_table.guarded = bool(on)

    def note_peer(self, addr: Address, now: float | None = None, nbytes: int = 0, heartbeat: bool = False,
                  signed: bool = False) -> None:
        """A valid datagram of ``nbytes`` came from ``addr`` (see :meth:`PeerTable.note`)."""
        if addr != self.target:
            self.peer_table.note(addr, time.monotonic() if now is None else now, nbytes, heartbeat, signed)

    def peers(self, now: float | None = None) -> list[Address]:
        """The stream peers: the ``udpout`` target and the proven addresses holding a slot."""
        out = [self.target] if self.target is not None else []
        out.extend(self.peer_table.streams(time.monotonic() if now is None else now))
        return out

    def candidates(self, now: float | None = None) -> list[Address]:
        """Addresses that send HEARTBEATs but are no stream peer (yet)."""
        return self.peer_table.candidates(time.monotonic() if now is None else now)

    def proven(self, addr: Address, now: float | None = None) -> bool:
        return addr == self.target or self.peer_table.proven(addr, time.monotonic() if now is None else now)

    def credit(self, addr: Address, now: float | None = None) -> float:
        """Bytes :meth:`sendto` may still send ``addr`` (inf where it is not paced)."""
        if addr == self.target:
            return float("inf")
        return self.peer_table.credit(addr, time.monotonic() if now is None else now)

    def sendto(self, data: bytes, addr: Address) -> bool:
        """Send one datagram (False: a socket error, or held back: ``addr`` unproven and out of credit)."""
        if self.peer_table.guarded and addr != self.target and \
                not self.peer_table.admit(addr, len(data), time.monotonic()):
            return False
        try:
            self.sock.sendto(data, addr)
        except OSError:  # full buffer, unreachable: count, never raise
            self.tx_errors += 1
            return False
        self.tx_datagrams += 1
        return True

    def send_all(self, data: bytes, now: float | None = None) -> int:
        n = 0
        for addr in self.peers(now):
            n += self.sendto(data, addr)
        return n

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:  # pragma: no cover
            pass


class Link:
    """An endpoint with its encoder and decoder: ``receive`` messages, ``send`` bytes."""

    def __init__(self, url: LinkUrl | str, system: int, component: int,
                 key: "bytes | Signing | None" = None, link_id: int = 0):
        self.endpoint = UdpEndpoint(url)
        signing = Signing.of(key)
        self.encoder = Encoder(system, component, signing, link_id)
        self.decoder = Decoder(signing, own=(system, component))
        self.key = None if signing is None else signing.key

    @property
    def counters(self):
        return self.decoder.counters

    def fileno(self) -> int:
        return self.endpoint.fileno()

    def receive(self, timeout_s: float) -> list[tuple[Message, Address]]:
        """Messages from the next datagram (possibly none), waiting at most ``timeout_s``."""
        got = self.endpoint.recv(timeout_s)
        if got is None:
            return []
        data, addr = got
        msgs = self.decoder.decode(data)
        if msgs:
            self.endpoint.note_peer(addr)
        return [(m, addr) for m in msgs]

    def send(self, data: bytes, addr: Address | None = None) -> int:
        if addr is not None:
            return int(self.endpoint.sendto(data, addr))
        return self.endpoint.send_all(data)

    def close(self) -> None:
        self.endpoint.close()

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
