"""The MAVLink parameter protocol over the one parameter table (companion/params.py).

- Exposed: every parameter except the SITL-only groups (sensor models, simulation).
- Ids: ArduPilot style, declared with each parameter (``ParamSpec.mav_id``, the rule and the
  prefixes in common/params.py): upper case, at most 16 characters, grouped by prefix
  (CTRL_KX, EKF_UWB_SIGMA, FAN_KPF), unique (checked at registration). A read or set finds
  its id in any case (MAVProxy upper-cases, a script may not). ``param_id_of`` and
  ``name_of`` convert; the Python names (parameter files, ``--set``) are unchanged.
- Types: floats REAL32; integers INT32; choices INT32 holding the choice's index (MAVSDK 4
  reads no UINT8 parameter: WRONG_TYPE).
  Integers are encoded byte-wise (the int's bytes in the float field) with the PX4 identity
  and C-cast (float(value)) with the ArduPilot identity, as those clients expect;
  AUTOPILOT_VERSION announces which.
- PARAM_SET is checked against the range and cross-constraints of the table, refused for
  robot configuration (read-only over MAVLink, ``ParamSpec.config_only``) and for a value
  that would leave the robot short of suction (companion/mavlink/param_safety.py), and
  refused for a station not in control while armed (companion/mavlink/gcs_control.py). A
  refused set is answered with PARAM_VALUE carrying the stored value and a STATUSTEXT with
  the reason; nothing is stored.
- Persistence: values that differ from the start-up configuration are written (atomically)
  to a JSON file and applied again at the next start.
"""

from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path
from typing import Callable

from pymavlink.dialects.v20 import common as ml

from common.params import MAV_ID_PREFIX
from companion.mavlink.param_safety import config_refusal, suction_refusal
from companion.params import Params, ParamSpec, spec, specs

# the groups that never go over MAVLink (SITL only: sensor models, simulation)
HIDDEN_GROUPS = {g for g, prefix in MAV_ID_PREFIX.items() if prefix is None}
MAV_PARAM_TYPE_UINT8, MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32 = (
    ml.MAV_PARAM_TYPE_UINT8, ml.MAV_PARAM_TYPE_INT32, ml.MAV_PARAM_TYPE_REAL32)


def param_id_of(name: str) -> str:
    """The MAVLink id of the parameter ``name`` (Python name)."""
    return spec(name).mav_id


# the companion's package holds every parameter a robot has (companion/__init__.py)
EXPOSED: tuple[ParamSpec, ...] = tuple(s for s in specs() if s.group not in HIDDEN_GROUPS)
assert all(s.mav_id for s in EXPOSED), "an exposed parameter without a MAVLink id"
_INDEX = {s.name: k for k, s in enumerate(EXPOSED)}
_BY_ID = {s.mav_id: s for s in EXPOSED}  # ids are upper case (common/params.py)


def name_of(param_id: str) -> str | None:
    """The parameter (Python name) a MAVLink id names, in any case; None if none."""
    s = _BY_ID.get(param_id.upper())
    return s.name if s else None


def unknown(param_id: str) -> str:
    """An unknown id, named with the id meant where it is a Python name (Kx: CTRL_KX)."""
    s = next((s for s in EXPOSED if s.name.lower() == param_id.lower()), None)
    return f"{param_id!r} is not an id: use {s.mav_id}" if s else f"no parameter {param_id!r}"


def mav_type(spec: ParamSpec) -> int:
    return MAV_PARAM_TYPE_INT32 if spec.choices or spec.kind is int else MAV_PARAM_TYPE_REAL32


def encode(spec: ParamSpec, value, bytewise: bool) -> float:
    """The float that PARAM_VALUE carries for ``value``."""
    if spec.choices:
        iv = spec.choices.index(value)
    elif spec.kind is int:
        iv = int(value)
    else:
        return float(value)
    if bytewise:
        return struct.unpack("<f", struct.pack("<i", iv))[0]
    return float(iv)


def decode(spec: ParamSpec, wire: float, bytewise: bool):
    """The value a PARAM_SET means (raises ValueError for a non-number)."""
    if spec.choices or spec.kind is int:
        if bytewise:
            raw = struct.pack("<f", wire)
            return struct.unpack("<i", raw)[0]
        if not math.isfinite(wire):
            raise ValueError(f"parameter {spec.name!r}: {wire!r} is not finite")
        return int(wire) if wire == int(wire) else wire
    return float(wire)


class ParamStore:
    """The live Params plus the file that carries operator changes across restarts."""

    def __init__(self, base: Params, path: str | Path | None,
                 warn: Callable[[str], None] = lambda s: None) -> None:
        self.base = base
        self.path = Path(path) if path else None
        self.saved: dict[str, object] = {}
        self.params = base
        if self.path and self.path.exists():
            try:
                data = json.loads(self.path.read_text())
                if not isinstance(data, dict):
                    raise ValueError("not a JSON object")
            except (OSError, ValueError) as e:
                warn(f"parameter file {self.path} ignored: {e}")
                data = {}
            for name, value in data.items():
                try:
                    self.params = self.params.replace(**{name: value})
                    self.saved[name] = value
                except (ValueError, TypeError) as e:
                    warn(f"saved parameter {name} ignored: {e}")

    def set(self, name: str, value) -> Params:
        """Apply and persist one value; ValueError (with the reason) if refused."""
        new = self.params.replace(**{name: value})
        self.params = new
        self.saved[name] = getattr(new, name)
        self._write()
        return new

    def _write(self) -> None:
        if not self.path:
            return
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        tmp.write_text(json.dumps(self.saved, indent=1, sort_keys=True))
        os.replace(tmp, self.path)


class ParamProtocol:
    """Vehicle side of PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET.

    ``send(msg)`` sends a pymavlink message; ``statustext(severity, text)`` reports;
    ``on_change(params)`` is called with the new Params after an accepted set.
    The list is streamed a few values per poll so a 300-parameter list does not block
    the control loop.
    """

    def __init__(self, mav, store: ParamStore, *, bytewise: bool, send, statustext,
                 on_change: Callable[[Params], None], per_poll: int = 40) -> None:
        self.mav, self.store, self.bytewise = mav, store, bytewise
        self.send, self.statustext, self.on_change = send, statustext, on_change
        self.per_poll = per_poll
        self._queue: list[int] = []

    def _value_msg(self, k: int):
        spec = EXPOSED[k]
        v = getattr(self.store.params, spec.name)
        return self.mav.param_value_encode(spec.mav_id.encode(), encode(spec, v, self.bytewise),
                                           mav_type(spec), len(EXPOSED), k)

    def handle(self, m) -> bool:
        t = m.get_type()
        if t == "PARAM_REQUEST_LIST":
            self._queue = list(range(len(EXPOSED)))
            self.poll()
        elif t == "PARAM_REQUEST_READ":
            k = None
            if m.param_index >= 0:
                if m.param_index < len(EXPOSED):
                    k = m.param_index
            else:
                name = name_of(_pid(m.param_id))
                k = _INDEX.get(name) if name else None
            if k is None:
                self.statustext(4, f"param read: {unknown(_pid(m.param_id))} / index {m.param_index}")
            else:
                self.send(self._value_msg(k))
        elif t == "PARAM_SET":
            self._set(m)
        else:
            return False
        return True

    def refuse(self, m, why: str | None) -> None:
        """Answer a PARAM_SET refused before it was read (the sender is not in control):
        the stored value, and the reason when given."""
        k = _INDEX.get(name_of(_pid(m.param_id)) or "")
        if k is not None:
            self.send(self._value_msg(k))
        if why:
            self.statustext(4, why)

    def _set(self, m) -> None:
        pid = _pid(m.param_id)
        name = name_of(pid)
        if name is None:
            self.statustext(4, f"param set refused: {unknown(pid)}")
            self._error(m, -1, ml.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            return
        k = _INDEX[name]
        spec = EXPOSED[k]
        why, new = config_refusal(spec, spec.mav_id), None
        if why is None:
            try:
                value = decode(spec, float(m.param_value), self.bytewise)
                if spec.choices and isinstance(value, float):
                    raise ValueError(f"parameter {name!r}: {value!r} is not a choice index")
                if isinstance(value, float) and math.isfinite(value):
                    value = float(f"{value:.7g}")  # what the float32 on the wire meant
                old = self.store.params
                candidate = old.replace(**{name: value})
                why = suction_refusal(old, candidate, spec.mav_id)
                if why is None:
                    new = self.store.set(name, value)
            except (ValueError, TypeError, OverflowError) as e:
                why = "param set refused: " + str(e).replace(f"parameter {name!r}", spec.mav_id, 1)
        if why:  # PARAM_ERROR (the protocol's refusal, for clients that read it), then the echo
            code = ml.MAV_PARAM_ERROR_PERMISSION_DENIED if not spec.tunable else ml.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
            self._error(m, k, code)
        self.send(self._value_msg(k))
        if why:
            self.statustext(4, why)
        else:
            self.on_change(new)

    def _error(self, m, index: int, code: int) -> None:
        self.send(self.mav.param_error_encode(m.get_srcSystem(), m.get_srcComponent(),
                                              _pid(m.param_id).encode()[:16], index, code))

    def poll(self) -> None:
        for _ in range(min(self.per_poll, len(self._queue))):
            self.send(self._value_msg(self._queue.pop(0)))


def _pid(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    return raw.split("\x00", 1)[0]

