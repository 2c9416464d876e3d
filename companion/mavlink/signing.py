"""MAVLink 2 message signing for the vehicle, as the MAVLink spec defines it, on pymavlink's
own implementation (``MAVLink.signing``, ``mavutil.setup_signing``: SHA-256 over the key and
the frame, 48-bit signature, 10 us timestamps since 2015-01-01, per-stream replay check).

Policy (ArduPilot's libraries/GCS_MAVLink/GCS_Signing.cpp, and parameter ``mav_signing``):
- With a key, every message must be correctly signed; unsigned or wrongly signed ones are
  dropped by the parser before dispatch, except RADIO_STATUS and RADIO (ArduPilot's accept
  list: a telemetry radio cannot sign). Unsigned HEARTBEATs are not let through: the
  ground-station failsafe watches heartbeats, and an unsigned one would hide a lost station.
  ArduPilot also trusts its USB channel 0; the companion has no such channel.
- Without a key: with ``mav_signing = key`` (ArduPilot's behaviour) the link is open; with
  ``required`` nothing but SETUP_SIGNING (and the accept list) is accepted.
- SETUP_SIGNING is accepted only while disarmed, and while a key is set only if it is itself
  correctly signed (the parser drops it otherwise). An all-zero key with timestamp 0 removes
  the key (as ArduPilot), refused with ``mav_signing = required``.
- The key and the timestamp are kept in a file with owner-only permissions (0600) next to
  the parameter file (``key_path_for``); the file can also be written aboard
  (``python -m companion.mavlink.signing KEYFILE PASSPHRASE``). The timestamp is saved every
  ``SAVE_EVERY_S`` (30 s) and at close, and restarts at least ``REPLAY_MARGIN`` past the saved one
  (as ArduPilot: a minute), never behind the wall clock: it never goes back.
- pymavlink records a stream's timestamp before it compares the signature, so one forged
  frame with a far-future timestamp would lock the real station out; ``Signing`` puts the
  stream's timestamp back when the signature is wrong.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Callable

from pymavlink.dialects.v20 import common as ml

EPOCH_2015 = 1420070400  # the signing timestamp's epoch (s since 1970)
REPLAY_MARGIN = 60 * 100_000  # 60 s in 10 us units, added to the saved timestamp at start
SAVE_EVERY_S = 30.0  # as ArduPilot; with REPLAY_MARGIN 60 s a lost save cannot let a replay in
MSG_RADIO = 166  # ardupilotmega RADIO: not in the common dialect
ACCEPT_UNSIGNED = frozenset({ml.MAVLINK_MSG_ID_RADIO_STATUS, MSG_RADIO})


def key_path_for(param_path: str | Path | None) -> Path | None:
    """Where the key lives: beside the parameter file (wallclimb-params.json ->
    wallclimb-params.signing.json); None when parameters are not persisted."""
    if not param_path:
        return None
    p = Path(param_path)
    return p.with_name(p.stem + ".signing.json")


def passphrase_to_key(passphrase: str) -> bytes:
    """SHA-256 of the passphrase: the key MAVProxy's ``signing setup`` and MAVSDK's
    examples derive (docs/mavlink.md)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def wall_timestamp(wall: Callable[[], float] = time.time) -> int:
    """The wall clock as a signing timestamp (10 us since 2015-01-01)."""
    return int((max(wall(), EPOCH_2015) - EPOCH_2015) * 100_000)


def _accept_unsigned(mav, msg_id: int) -> bool:
    return msg_id in ACCEPT_UNSIGNED


class KeyFile:
    """The key and the last timestamp, in a JSON file only its owner can read or write."""

    def __init__(self, path: Path | None) -> None:
        self.path = path

    def load(self) -> tuple[bytes | None, int, str | None]:
        """(key or None, timestamp, warning or None)."""
        if self.path is None or not self.path.exists():
            return None, 0, None
        warn = None
        try:
            mode = self.path.stat().st_mode & 0o777
            if mode & 0o077:
                os.chmod(self.path, 0o600)
                warn = f"signing key file {self.path} was mode {mode:o}: now 600"
            data = json.loads(self.path.read_text())
            key = bytes.fromhex(data["key"])
            if len(key) != 32:
                raise ValueError(f"a key has 32 bytes, not {len(key)}")
            return key, int(data.get("timestamp", 0)), warn
        except (OSError, ValueError, KeyError, TypeError) as e:
            return None, 0, f"signing key file {self.path} ignored: {e}"

    def save(self, key: bytes | None, timestamp: int) -> None:
        if self.path is None:
            return
        if key is None:
            self.path.unlink(missing_ok=True)
            return
        tmp = self.path.with_name(self.path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.fchmod(fd, 0o600)
            os.write(fd, json.dumps({"key": key.hex(), "timestamp": int(timestamp)}).encode())
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, self.path)


class Signing:
    """Signing on one pymavlink connection (``conn``: mavutil connection).

    ``mode()`` reads parameter mav_signing; ``warn(text)`` reports a problem with the file.
    """

    def __init__(self, conn, key_path: Path | None, mode: Callable[[], str], *,
                 warn: Callable[[str], None] = lambda s: None,
                 wall: Callable[[], float] = time.time, clock: Callable[[], float] = time.monotonic) -> None:
        self.conn, self.mav, self.mode, self.wall, self.clock = conn, conn.mav, mode, wall, clock
        self.file = KeyFile(key_path)
        self.refused = 0  # messages refused here (required, no key); the parser counts the rest
        self._saved_ts = 0
        self._next_save = clock() + SAVE_EVERY_S
        self._guard_streams()
        key, ts, why = self.file.load()
        if why:
            warn(why)
        if key is not None:
            self._activate(key, max(ts + REPLAY_MARGIN, wall_timestamp(wall)))
            self._saved_ts = ts

    @property
    def key(self) -> bytes | None:
        return self.mav.signing.secret_key

    @property
    def timestamp(self) -> int:
        return self.mav.signing.timestamp

    @property
    def rejected(self) -> int:
        """Unsigned or wrongly signed messages refused (by the parser, and here)."""
        return self.mav.signing.reject_count + self.refused

    def _guard_streams(self) -> None:
        """A wrongly signed frame must not move its stream's timestamp (module docstring)."""
        mav = self.mav
        check = mav.check_signature

        def checked(msgbuf, src_system, src_component):
            stream = (msgbuf[-13], src_system, src_component)
            before = mav.signing.stream_timestamps.get(stream)
            ok = check(msgbuf, src_system, src_component)
            if not ok:
                if before is None:
                    mav.signing.stream_timestamps.pop(stream, None)
                else:
                    mav.signing.stream_timestamps[stream] = before
            return ok
        mav.check_signature = checked

    def _activate(self, key: bytes, timestamp: int) -> None:
        self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=_accept_unsigned,
                                initial_timestamp=int(timestamp), link_id=0)

    def admit(self, m) -> bool:
        """Whether a parsed message may be dispatched. With a key the parser already dropped
        what is not correctly signed (or on the accept list)."""
        if self.key is not None or self.mode() != "required":
            return True
        if m.get_msgId() in ACCEPT_UNSIGNED or m.get_type() == "SETUP_SIGNING":
            return True
        self.refused += 1
        return False

    def setup(self, m, armed: bool) -> tuple[bool, str]:
        """Handle SETUP_SIGNING: (accepted, what to tell the ground station)."""
        if armed:
            return False, "signing setup refused: armed"
        if self.key is not None and not getattr(m, "_signed", False):
            self.refused += 1
            return False, "signing setup refused: not signed with the current key"
        key = bytes(m.secret_key)
        if not any(key) and m.initial_timestamp == 0:
            if self.mode() == "required":
                return False, "signing key removal refused: mav_signing is 'required'"
            self.conn.disable_signing()
            self.file.save(None, 0)
            return True, "signing key removed: signing off"
        ts = max(int(m.initial_timestamp), self.timestamp, wall_timestamp(self.wall))
        self._activate(key, ts)
        self.save()
        return True, "signing key set: signing required"

    def save(self) -> None:
        if self.key is not None:
            self.file.save(self.key, self.timestamp)
            self._saved_ts = self.timestamp

    def poll(self) -> None:
        """Persist the timestamp now and then (ArduPilot saves it every 30 s)."""
        now = self.clock()
        if now >= self._next_save:
            self._next_save = now + SAVE_EVERY_S
            if self.key is not None and self.timestamp != self._saved_ts:
                self.save()

    def close(self) -> None:
        try:
            self.save()
        except OSError:
            pass


def main(argv: list[str] | None = None) -> int:
    """Write a key file aboard: ``python -m companion.mavlink.signing KEYFILE PASSPHRASE``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m companion.mavlink.signing KEYFILE PASSPHRASE\n"
              "  KEYFILE: beside the parameter file, e.g. wallclimb-params.signing.json", file=sys.stderr)
        return 2
    path = Path(args[0])
    _, old_ts, _ = KeyFile(path).load()
    KeyFile(path).save(passphrase_to_key(args[1]), max(old_ts, wall_timestamp()))
    print(f"signing key written to {path} (mode 600)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
