"""MAVLink 2 over UDP: the only package that imports pymavlink.

- :mod:`rlpilot.link.codec`: messages of the contract, encode/decode with signing, PWM
  mapping, pitch <-> quaternion.
- :mod:`rlpilot.link.endpoint`: ``udpin:``/``udpout:`` URLs, non-blocking UDP endpoints
  whose every receive has a timeout.
- :mod:`rlpilot.link.gcs`: the ground-station helper (``rlpilot set-pitch``).
- :mod:`rlpilot.link.trace`: per-frame traces of the link processes.

The wire contract in rlpilot's words: ``rlpilot/link/README.md``.
"""
