"""Who a UDP endpoint streams to, and how much it may send to an address it does not know.

An address that sent a valid message is tracked. It becomes a *stream peer* (gets what
:meth:`PeerTable.peers` lists: HEARTBEAT, telemetry, STATUSTEXT) once it has proven
itself, while one of ``MAX_PEERS`` slots is free: first come, first served, so a
newcomer never evicts an active stream peer. The ``udpout`` target is always one and
takes no slot.

On a *guarded* table (a ground-station port) an address proves itself by a signed frame
(with a key, every accepted frame is one) or by a HEARTBEAT stream spanning
``HEARTBEAT_PROOF_S``; that proof lapses after ``HEARTBEAT_LAPSE_S`` without a HEARTBEAT.
Until then what may be sent to it (acks, parameter values, requested messages) is paced
by its credit: ``REPLY_ALLOWANCE`` once, plus ``REPLY_RATIO`` × every byte it sends,
banked up to ``CREDIT_CAP``. A source address can be forged: so a datagram sent in a
bystander's name makes us send the bystander at most a few times its size, and no
stream: a stream takes a HEARTBEAT at least every ``HEARTBEAT_LAPSE_S``. (Those too can be
forged, unsigned, by a process that keeps sending them: where local processes are not
trusted, sign the link or give the autopilot ``--gcs udpout:``.) On an unguarded table
any valid sender is proven at once.

At most ``MAX_PEERS + MAX_CANDIDATES`` addresses are tracked; a new one evicts, among
those that hold no slot, one that never sent a HEARTBEAT first (so a flood from many
ports cannot keep a heartbeating ground station from proving itself), else the least
recently heard. All are forgotten after ``PEER_EXPIRY_S`` of silence.
"""

from __future__ import annotations

PEER_EXPIRY_S = 10.0       # an address silent this long is forgotten
MAX_PEERS = 8              # stream slots (besides the udpout target)
MAX_CANDIDATES = 64        # addresses tracked that hold no slot
HEARTBEAT_PROOF_S = 0.9    # HEARTBEATs spanning this long prove an address (a 1 Hz stream, with jitter)
HEARTBEAT_LAPSE_S = 2.5    # ... and the proof lapses after this long without one (1 Hz, one lost)
REPLY_RATIO = 4            # an unproven address is sent at most this many bytes per byte it sent,
REPLY_ALLOWANCE = 64       # plus this once (so that one command gets its ack),
CREDIT_CAP = 4096          # and never more credit than this is banked

Address = tuple[str, int]


class Peer:
    """What is known of one address that sent a valid message."""

    __slots__ = ("last", "hb_first", "hb_last", "trusted", "credit", "stream")

    def __init__(self, now: float):
        self.last = now                     # the last valid datagram
        self.hb_first: float | None = None  # the HEARTBEAT stream: its first and last one
        self.hb_last: float | None = None
        self.trusted = False                # proven for good: a signed frame (or an unguarded table)
        self.credit = REPLY_ALLOWANCE       # bytes it may still be sent while unproven
        self.stream = False                 # holds a stream slot

    def proven(self, now: float) -> bool:
        if self.trusted:
            return True
        hb = self.hb_last
        return hb is not None and hb - self.hb_first >= HEARTBEAT_PROOF_S and now - hb <= HEARTBEAT_LAPSE_S


class PeerTable:
    """The addresses an endpoint heard, their proof and their credit (see the module)."""

    def __init__(self, guarded: bool = False):
        self.guarded = guarded
        self._peers: dict[Address, Peer] = {}
        self.held = 0        # sends to unproven addresses held back (no credit left)
        self.held_bytes = 0

    def __contains__(self, addr: Address) -> bool:
        return addr in self._peers

    def note(self, addr: Address, now: float, nbytes: int = 0, heartbeat: bool = False,
             signed: bool = False) -> None:
        """A valid datagram of ``nbytes`` came from ``addr`` (with a HEARTBEAT in it; with
        frames whose signature was checked)."""
        peers = self._peers
        p = peers.get(addr)
        if p is None:
            if len(peers) >= MAX_PEERS + MAX_CANDIDATES and not self._evict_candidate():
                return
            p = peers[addr] = Peer(now)
        p.last = now
        if heartbeat:
            if p.hb_last is None or now - p.hb_last > HEARTBEAT_LAPSE_S:
                p.hb_first = now  # a new stream
            p.hb_last = now
        if signed or not self.guarded:
            p.trusted = True
        credit = p.credit + REPLY_RATIO * nbytes
        p.credit = credit if credit < CREDIT_CAP else CREDIT_CAP
        if not p.stream and p.proven(now) and sum(q.stream for q in peers.values()) < MAX_PEERS:
            p.stream = True

    def _evict_candidate(self) -> bool:
        """Forget the least recently heard address that holds no stream slot."""
        idle = [(p.hb_last is not None, p.last, a) for a, p in self._peers.items() if not p.stream]
        if not idle:
            return False
        del self._peers[min(idle)[2]]
        return True

    def streams(self, now: float) -> list[Address]:
        """The addresses holding a stream slot (the silent forgotten, lapsed proofs freed)."""
        peers = self._peers
        for a in [a for a, p in peers.items() if now - p.last > PEER_EXPIRY_S]:
            del peers[a]
        out = []
        for a, p in peers.items():
            if p.stream:
                if p.proven(now):
                    out.append(a)
                else:
                    p.stream = False
        return out

    def candidates(self, now: float) -> list[Address]:
        """Addresses that send HEARTBEATs but hold no stream slot."""
        return [a for a, p in self._peers.items()
                if not p.stream and p.hb_last is not None and now - p.last <= PEER_EXPIRY_S]

    def proven(self, addr: Address, now: float) -> bool:
        p = self._peers.get(addr)
        return p is not None and p.proven(now)

    def credit(self, addr: Address, now: float) -> float:
        """Bytes ``addr`` may still be sent (inf where it is proven or the table unguarded)."""
        if not self.guarded:
            return float("inf")
        p = self._peers.get(addr)
        if p is None:
            return 0
        return float("inf") if p.proven(now) else p.credit

    def admit(self, addr: Address, nbytes: int, now: float) -> bool:
        """May ``nbytes`` go to ``addr`` now? (Spends its credit if it is unproven.)"""
        if not self.guarded:
            return True
        p = self._peers.get(addr)
        if p is not None and p.proven(now):
            return True
        if p is None or p.credit < nbytes:
            self.held += 1
            self.held_bytes += nbytes
            return False
        p.credit -= nbytes
        return True
