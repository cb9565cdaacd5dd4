"""MAVLink 2 message signing, as MAVProxy's ``signing setup``, with per-process state.

- The key is SHA-256 of the passphrase's UTF-8 bytes (the first line of a key file).
- Outgoing frames carry a 48-bit timestamp (10 µs units since 2015-01-01). One
  :class:`Signing` object serves every link of a process: its clock never goes
  backwards and never repeats across links.
- Incoming frames are accepted only with a valid signature and a timestamp newer than
  the last one accepted for their stream (link id, system, component). The table is
  the process's, not a socket's: a signed frame seen on one link cannot be replayed on
  another. The signature is checked before the timestamp is recorded, so a forged frame
  cannot block a genuine stream; only frames with a valid signature create streams. A
  timestamp that could not be accepted anyway is refused before the (costly) SHA-256.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from pathlib import Path

from rlpilot.link.messages import LinkError

SIGNING_EPOCH_S = 1420070400  # 2015-01-01 UTC
NEW_STREAM_MAX_AGE = 6_000_000  # 60 s in 10 µs units (MAVLink signing spec)
MAX_STREAMS = 1024
KEY_FILE_MAX_BYTES = 4096

# reasons a signed frame is not accepted (the counter names of RxCounters)
UNSIGNED, BAD_SIGNATURE, REPLAYED = "unsigned", "bad_signature", "replayed"


def passphrase_key(passphrase: str) -> bytes:
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_signing_key(path: str | Path) -> bytes:
    """Key = SHA-256 of the passphrase on the file's first line (whitespace stripped)."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > KEY_FILE_MAX_BYTES:
            raise LinkError(f"expected a signing key file of at most {KEY_FILE_MAX_BYTES} bytes, got "
                            f"{size} bytes in {str(p)!r}")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LinkError(f"expected a signing key file, got no file at {str(p)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LinkError(f"cannot read signing key file {str(p)!r}: {exc}") from None
    lines = text.splitlines()
    phrase = lines[0].strip() if lines else ""
    if not phrase:
        raise LinkError(f"expected a passphrase on the first line of {str(p)!r}, got an empty line")
    return passphrase_key(phrase)


def signing_now() -> int:
    """The current signing timestamp (10 µs units since 2015-01-01)."""
    return int((max(time.time(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 100_000)


class Signing:
    """A process's signing state: the key, one outgoing clock, one replay table."""

    def __init__(self, key: bytes):
        if not isinstance(key, (bytes, bytearray)) or len(key) != 32:
            raise ValueError(f"expected a 32-byte signing key, got {type(key).__name__} of "
                             f"{len(key) if isinstance(key, (bytes, bytearray)) else '?'} bytes")
        self.key = bytes(key)
        self.timestamp = signing_now()
        self.streams: dict[tuple[int, int, int], int] = {}
        self.hashes = 0  # signatures computed to check incoming frames (the costly step)

    @classmethod
    def of(cls, key: "bytes | Signing | None") -> "Signing | None":
        """``None``, a shared :class:`Signing`, or a new one for a bare key."""
        if key is None or isinstance(key, Signing):
            return key
        return cls(key)

    def sign(self, frame: bytes, link_id: int) -> bytes:
        """The 13 signature bytes (link id, timestamp, signature) for an unsigned-so-far frame."""
        now = signing_now()
        ts = now if now > self.timestamp else self.timestamp + 1
        self.timestamp = ts
        tail = bytes((link_id & 0xFF,)) + ts.to_bytes(6, "little")
        return tail + hashlib.sha256(self.key + frame + tail).digest()[:6]

    def check(self, frame, src_system: int, src_component: int) -> str | None:
        """``None`` if a signed frame (bytes-like, signature included) is genuine and new,
        else the reason (:data:`BAD_SIGNATURE` or :data:`REPLAYED`).

        The cheap check first: a timestamp not newer than its stream's (or a new stream's
        older than 60 s) is refused before the SHA-256 is computed; nothing is recorded
        before the signature is found genuine."""
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, src_system, src_component)
        streams = self.streams
        last = streams.get(stream)
        if last is not None:
            if ts <= last:
                return REPLAYED
        elif ts + NEW_STREAM_MAX_AGE < signing_now():
            return REPLAYED
        self.hashes += 1
        expect = hashlib.sha256(self.key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(expect, bytes(frame[-6:])):
            return BAD_SIGNATURE
        if last is None and len(streams) >= MAX_STREAMS:
            del streams[min(streams, key=streams.__getitem__)]
        streams[stream] = ts
        if ts > self.timestamp:  # our clock follows the newest genuine one
            self.timestamp = ts
        return None
