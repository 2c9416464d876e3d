"""The robot's devices emulated: the plant in real time behind the robot file's ports, each
device speaking its own protocol, so the companion runs on its real drivers.

    sitl devices --robot examples/paper_robot_emulated.toml [--scenario NAME] [--seed N]
                 [--duration S] [--log PATH.mcap] [--set name=value ...] [--allow-missing]

The world is sitl/world.py's (plant, sensor models, the robot parked and holding on), on the
robot file's parameters (a scenario's and ``--set plant.NAME=V`` on top, as ``sitl serve``).
Not lockstep: real drivers are not. Every ``step_s`` of time.monotonic the loop takes the
actuator set-points the emulated motor controllers hold, steps the plant over that time, polls
the sensor models (their noise, latency and rates: sitl/sensors.py) and hands each record that
arrived to its device's emulator, which writes the bytes or registers the real device would:
    uwb (nlink)         NLink Tag Frame0 on a pty (sitl/devices/nlink_emu.py)
    imu (witmotion)     WitMotion frames on a pty (sitl/devices/witmotion_emu.py)
    gauge (bmp3xx)      two BMP390s' registers on a Unix-socket I2C bus (sitl/devices/baro_emu.py)
    tracks (odrive_can) two ODrive axes, CANSimple (sitl/devices/odrive_emu.py)
    fan (vesc_can)      a VESC (sitl/devices/vesc_emu.py)
and the CAN nodes share one SLCAN adapter on a pty per [buses] table (sitl/devices/can_emu.py).
The plant's sprocket set-points are the ODrive axes' velocity set-points (0 while an axis is
not in closed-loop velocity control: a robot's track is then free, which the plant cannot
show, so it stops it; the log gets a warning event each time an axis leaves closed-loop
velocity control), the fan's the VESC's (0 once its command timeout released it).

Time: simulated time is wall time since the start (the plant steps exactly what passed, in
whole plant steps); the truth goes to the MCAP log (--log, as ``sitl serve``'s: /truth,
/commands, events) with ``monotonic_origin_s`` in its metadata, the host's monotonic clock at
sim time 0, so the companion's log (which records its own origin) lines up with it. A plant
event that ends the run is an error event; at the end a run-end event says why the run ended
and how many steps were taken late, if any were.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
from companion.mcaplog import McapLog
from companion.params import Params
from companion.robot_file import Device, RobotFile
from mission.reference import Pose
from sitl.devices.pty_port import PtyPort
from sitl.world import TRUTH_FIELDS, SimWorld

CMD_FIELDS = ("omega1_cmd_rps", "omega2_cmd_rps", "fan_cmd_rpm")
ENDING = ("detached", "tipped", "slid")  # plant events after which the run has no meaning
STEP_S = 0.005  # 200 Hz: a set-point sent every 10 ms reaches the plant within half a period
#: a step that starts more than this many steps behind the wall clock is counted late
#: (behind_steps, in the run-end event); late or not, the loop does not sleep until it has
#: caught up, one step_s of plant time per step
MAX_CATCH_UP_STEPS = 20
ROLE_OF = {UwbMeasurement: "uwb", ImuMeasurement: "imu", PressureMeasurement: "gauge", EncoderMeasurement: "encoders"}


class MissingEmulatorError(RuntimeError):
    pass


class _Emu:
    """One device's emulator as the loop sees it: ``take(rec)`` a record of its kind,
    ``service(t_s)`` each step, ``close()``; a motor controller also ``tracks(t_s)`` or ``fan(t_s)``."""

    def take(self, rec) -> None: ...
    def service(self, t_s: float) -> None: ...
    def close(self) -> None: ...


class _Uwb(_Emu):
    def __init__(self, d: Device, ctx) -> None:
        from sitl.devices.nlink_emu import NlinkTagEmulator
        c = d.calibration
        self.port = PtyPort(link=d.port)
        self.emu = NlinkTagEmulator(self.port, origin_m=(c["origin_x_m"], c["origin_y_m"]),
                                    yaw_rad=math.radians(c["yaw_deg"]))
        self.take = self.emu.emit

    def close(self) -> None:
        self.port.close()


class _Imu(_Emu):
    def __init__(self, d: Device, ctx) -> None:
        from sitl.devices.witmotion_emu import WitMotionEmulator
        self.port = PtyPort(link=d.port)
        self.emu = WitMotionEmulator(self.port, wall_inclination_deg=ctx.p.gamma_deg, **d.calibration)
        self.take = self.emu.emit  # which reads the driver's configuration writes first

    def close(self) -> None:
        self.port.close()


class _Gauge(_Emu):
    def __init__(self, d: Device, ctx) -> None:
        from sitl.devices.baro_emu import BaroEmulator
        spec = ctx.robot.buses[d.bus].spec
        if not spec.startswith("unix:"):
            raise ValueError(f"devices.{d.name}: the emulator serves an I2C bus at unix:/path, not {spec!r}")
        self.emu = BaroEmulator(clock=time.monotonic, chamber_addr=d.options["chamber_address"],
                                ambient_addr=d.options["ambient_address"])
        self.server = self.emu.serve(spec[5:])
        self.take = self.emu.push

    def service(self, t_s: float) -> None:
        self.server.handle(0.0)

    def close(self) -> None:
        self.server.close()


class _Tracks(_Emu):
    def __init__(self, d: Device, ctx) -> None:
        from sitl.devices.odrive_emu import feed, track_axes
        # a frame per encoder-model sample (odrive_emu.py): at 10 ms each went twice (801 records of 394 samples in 8 s)
        self.left, self.right = track_axes(d.options["left_node"], d.options["right_node"], encoder_period_s=0.0, **d.calibration)
        self._feed = feed
        self._ctx = ctx
        self._driving = [False, False]  # in closed-loop velocity control (at power-up: IDLE)
        ctx.attach(d.bus, [self.left, self.right])

    def take(self, rec: EncoderMeasurement) -> None:
        self._feed(self.left, self.right, rec)

    def tracks(self, t_s: float) -> tuple[float, float]:
        """The axes' sprocket set-points; an axis not in closed-loop velocity control (None:
        no torque, its track free) is given as 0 and each change is an event in the log."""
        w = (self.left.omega_cmd_rps, self.right.omega_cmd_rps)
        for k, (side, axis) in enumerate((("left", self.left), ("right", self.right))):
            if (w[k] is not None) != self._driving[k]:
                self._driving[k] = w[k] is not None
                self._ctx.event(t_s, *_axis_change(side, axis, self._driving[k]))
        return tuple(0.0 if v is None else v for v in w)


def _axis_change(side: str, axis, driving: bool) -> tuple[str, str]:
    """(text, level) of the event: an axis entered or left closed-loop velocity control."""
    if driving:
        return f"tracks: {side} axis (node {axis.node_id}) in closed-loop velocity control", "info"
    return (f"tracks: {side} axis (node {axis.node_id}) left closed-loop velocity control (axis state "
            f"{axis.axis_state}, error {axis.axis_error:#x}, control mode {axis.control_mode}): its track "
            "would be free, a robot could roll down; the plant holds its sprocket at 0 rad/s", "warning")


class _Fan(_Emu):
    def __init__(self, d: Device, ctx) -> None:
        from sitl.devices.vesc_emu import VescNode
        c = d.calibration
        self.node = VescNode(d.options["controller_id"], pole_pairs=c["pole_pairs"], timeout_s=c["esc_timeout_s"],
                             rated_rpm=ctx.p.fan_max_rpm)
        # the robot was put on the wall with its fan running: the VESC holds that speed as it
        # holds any last set-point (with its timeout disabled, until the companion commands it;
        # with a timeout, until that passes)
        self.node.erpm_cmd = c["sign"] * round(ctx.world.initial_fan_rpm * c["pole_pairs"])
        self.node.t_cmd = 0.0
        ctx.attach(d.bus, [self.node])

    def fan(self, t_s: float) -> float:
        return self.node.commanded_rpm(t_s)

    def measured(self, rpm: float) -> None:
        self.node.set_measured_rpm(rpm)


EMULATORS: dict[str, type] = {"nlink": _Uwb, "witmotion": _Imu, "bmp3xx": _Gauge, "odrive_can": _Tracks,
                              "vesc_can": _Fan}


def _whole_plant_steps(step_s: float, plant_rate_hz: float) -> float:
    """``step_s`` if it is a whole number of plant periods, else ValueError: the plant steps
    whole periods, so any other step runs it slower or faster than real time."""
    n = round(step_s * plant_rate_hz)
    if n < 1 or abs(step_s * plant_rate_hz - n) > 1e-6:
        ms = 1000.0 / plant_rate_hz
        raise ValueError(f"step {step_s * 1000.0:g} ms: the plant steps whole periods of {ms:g} ms "
                         f"(plant_rate_hz {plant_rate_hz:g}), so the step is one of {ms:g}, {2 * ms:g}, "
                         f"{3 * ms:g}, ... ms")
    return step_s


class DeviceEmulator:
    """The plant in real time behind the robot file's devices (module docstring)."""

    def __init__(self, robot: RobotFile, p: Params, start: tuple[float, float, float], *,
                 belief: Params | None = None, log_path: str | os.PathLike | None = None, step_s: float = STEP_S,
                 allow_missing: bool = False, name: str = "devices",
                 say: Callable[[str], None] = lambda s: print(f"sitl devices: {s}", file=sys.stderr, flush=True),
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.robot, self.p, self.say, self.clock, self.name = robot, p, say, clock, name
        self.step_s = _whole_plant_steps(step_s, p.plant_rate_hz)
        self.world = SimWorld(p, Pose(*start), wire=False, belief=belief if belief is not None else robot.params)
        self.devices: dict[str, _Emu] = {}
        self.missing: list[str] = []
        self._nodes: dict[str, list] = {}
        self.adapters: dict[str, Any] = {}
        self.behind_steps = 0  # plant steps taken late, to catch up with the wall clock
        try:
            for dname, d in robot.devices.items():
                try:
                    self.devices[dname] = EMULATORS[d.driver](d, self)
                except ImportError as e:
                    if not allow_missing:
                        raise MissingEmulatorError(f"devices.{dname}: no emulator for driver {d.driver!r} in "
                                                   f"this tree ({e}); --allow-missing runs without it") from None
                    self.missing.append(dname)
            for bus, nodes in self._nodes.items():
                try:
                    self.adapters[bus] = self._adapter(bus, nodes)
                except ImportError as e:
                    on_bus = [n for n in self.devices if robot.devices[n].bus == bus]
                    if not allow_missing:
                        raise MissingEmulatorError(f"buses.{bus}: no SLCAN adapter emulator in this tree ({e}); "
                                                   "--allow-missing runs without its devices") from None
                    for n in on_bus:
                        self.devices.pop(n).close()
                    self.missing += on_bus
        except BaseException:
            self.close()
            raise
        self.by_role = {r: self.devices[d.name] for r in ("uwb", "imu", "gauge", "encoders", "tracks", "fan")
                        if (d := robot.by_role(r)) is not None and d.name in self.devices}
        self.log = self._open_log(log_path)

    # --- wiring ----------------------------------------------------------------------------------
    def attach(self, bus: str, nodes: list) -> None:
        """CAN nodes on the [buses] table ``bus`` (one adapter each, made once all are known)."""
        self._nodes.setdefault(bus, []).extend(nodes)

    def _adapter(self, bus: str, nodes: list):
        from sitl.devices.can_emu import SlcanAdapter
        kind, _, rest = self.robot.buses[bus].spec.partition(":")
        if kind != "slcan":
            raise ValueError(f"buses.{bus}: the emulator plays an SLCAN adapter (slcan:/path), not {kind!r}")
        return SlcanAdapter(PtyPort(link=rest.rpartition("@")[0] or rest), nodes)

    def event(self, t_s: float, text: str, level: str = "info") -> None:
        """An event in the truth log (if there is one)."""
        if self.log is not None:
            self.log.event(t_s, text, level)

    def ports(self) -> dict[str, str]:
        """Where each emulated device is (for the robot file's reader)."""
        out = {n: self.robot.devices[n].port for n in self.devices if self.robot.devices[n].port}
        out.update({f"bus {b}": self.robot.buses[b].spec for b in self.adapters})
        gauge = self.robot.by_role("gauge")
        if gauge is not None and gauge.name in self.devices:
            out[gauge.name] = self.robot.buses[gauge.bus].spec
        return out

    def _open_log(self, path) -> McapLog | None:
        if not path:
            return None
        log = McapLog(path)
        log.metadata("run", {"scenario": self.name, "process": "sitl devices", "robot": self.robot.name,
                             "seed": str(self.p.seed), "step_s": repr(self.step_s)})
        log.metadata("params", self.p.as_dict())
        log.channel("/truth", TRUTH_FIELDS)
        log.channel("/commands", CMD_FIELDS)
        return log

    # --- the loop ---------------------------------------------------------------------------------
    def actuators(self, t_s: float) -> tuple[float, float, float]:
        """What the emulated motor controllers hold: missing ones hold the start (tracks still,
        the fan at its holding speed)."""
        tr, fan = self.by_role.get("tracks"), self.by_role.get("fan")
        w1, w2 = tr.tracks(t_s) if tr is not None else (0.0, 0.0)
        return w1, w2, fan.fan(t_s) if fan is not None else self.world.initial_fan_rpm

    def step(self, t_s: float) -> list[str]:
        """One step at sim time t_s: set-points in, the plant over step_s, records out;
        returns the plant events that end the run."""
        for a in self.adapters.values():
            a.service(t_s)
        for dev in self.devices.values():
            dev.service(t_s)
        self.world.command(*self.actuators(t_s))
        self.world.step(self.step_s)
        tr = self.world.truth()
        fan = self.by_role.get("fan")
        if fan is not None:
            fan.measured(tr.fan_rpm)
        for rec in self.world.observe(tr):
            dev = self.by_role.get(ROLE_OF.get(type(rec)))
            if dev is not None:
                dev.take(rec)
        for a in self.adapters.values():
            a.service(tr.t_s)  # the nodes' answers at the new time
        return [n for n, _ in self.world.new_events() if n in ENDING]

    def run(self, duration_s: float | None = None, stop: Callable[[], bool] = lambda: False) -> str:
        """Real time until ``duration_s`` of sim time, ``stop()``, or a plant event; returns why."""
        clock = self.clock
        t0 = clock()
        if self.log is not None:
            # the whole clock again, the origin added: a reader keeps one record of a name
            # (companion/mcap_recover.py, the last), and each says what McapLog's first did
            self.log.metadata("clock", {"epoch_ns": self.log.epoch_ns, "time_base": "sim",
                                        "monotonic_origin_s": repr(t0)})
            self.log.event(0.0, f"sitl devices start: {self.robot.name}" +
                           (f" (without {', '.join(self.missing)})" if self.missing else ""))
        log_every = max(1, int(round(1.0 / (self.p.log_rate_hz * self.step_s))))
        k, reason = 0, "stopped"
        while not stop():
            t = k * self.step_s
            if duration_s is not None and t >= duration_s - 1e-9:
                reason = f"duration {duration_s:g} s reached"
                break
            lag = t0 + t - clock()
            if lag > 0:
                time.sleep(lag)
            elif -lag > MAX_CATCH_UP_STEPS * self.step_s:
                self.behind_steps += 1
            if self.log is not None and k % log_every == 0:
                tr = self.world.truth()
                self.log.write("/truth", tr.t_s, [getattr(tr, f) for f in TRUTH_FIELDS])
                self.log.write("/commands", tr.t_s, self.world.cmd)
                self.log.write_pose(tr.t_s, tr.x_m, tr.y_m, tr.psi_rad)
            ended = self.step(t)
            k += 1
            if ended:
                reason = f"ended by {ended[0]}"
                if self.log is not None:
                    self.log.event(self.world.truth().t_s, f"plant event: {ended[0]}", "error")
                break
        return reason

    def close(self, reason: str = "closed") -> None:
        for a in self.adapters.values():
            a.port.close() if hasattr(a, "port") else None
        for dev in self.devices.values():
            dev.close()
        log, self.log = getattr(self, "log", None), None
        if log is not None:
            t = self.world.truth().t_s
            log.event(t, f"run end: {reason}" + (f"; {self.behind_steps} steps late" if self.behind_steps else ""))
            log.close()


def load_world(robot: RobotFile, scenario: str | None, sets: list[str], seed: int | None):
    """(the world's Params, the start pose, the run's name, the robot's belief): the robot
    file's parameters, a scenario's on top, then --set (plant.NAME=V: the world only)."""
    from sitl.plant_truth import split_assignments, truth_params
    p, start, name, plant = robot.params, robot.start, robot.name, {}
    if scenario:
        from sitl.scenario import load
        scn = load(scenario)
        p, name, plant = scn.make_params(p), scn.name, dict(scn.plant)
        start = (scn.initial.x_m, scn.initial.y_m, scn.initial.psi_rad)
    sets = list(sets) + ([f"seed={seed}"] if seed is not None else [])
    belief_sets, plant_sets = split_assignments(sets)
    belief = p.with_assignments(belief_sets)
    return truth_params(belief, {**plant, **plant_sets}), start, name, belief


def main(argv: list[str] | None = None) -> int:
    import argparse
    import signal
    from companion.robot_file import RobotFileError, load
    ap = argparse.ArgumentParser(prog="sitl devices", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True, type=Path, help="the robot file (its ports are created here)")
    ap.add_argument("--scenario", help="a shipped scenario or .toml: its parameters and start pose")
    ap.add_argument("--seed", type=int, help="the sensor models' seed (parameter 'seed')")
    ap.add_argument("--duration", type=float, help="end after this much time (s)")
    ap.add_argument("--log", help="MCAP log of the truth and the set-points")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--step-ms", type=float, default=STEP_S * 1000.0, help="the loop's step (ms): a whole number of plant periods (1000 / plant_rate_hz ms)")
    ap.add_argument("--allow-missing", action="store_true",
                    help="run without the devices whose emulator is not in this tree (their set-points held)")
    a = ap.parse_args(argv)
    try:
        robot = load(a.robot)
        p, start, name, belief = load_world(robot, a.scenario, a.sets, a.seed)
        emu = DeviceEmulator(robot, p, start, belief=belief, log_path=a.log, step_s=a.step_ms / 1000.0,
                             allow_missing=a.allow_missing, name=name)
    except (RobotFileError, MissingEmulatorError, OSError, ValueError) as e:
        print(f"sitl devices: {e}", file=sys.stderr)
        return 2
    stopping = []
    signal.signal(signal.SIGINT, lambda *_: stopping.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    emu.say("ready: " + ", ".join(f"{k} {v}" for k, v in emu.ports().items()) +
            (f"; not emulated: {', '.join(emu.missing)}" if emu.missing else ""))
    wall0 = time.monotonic()
    reason = "stopped"
    try:
        reason = emu.run(a.duration, stop=lambda: bool(stopping))
    finally:
        t = emu.world.truth().t_s
        emu.close(reason)
        emu.say(f"run end at t = {t:.2f} s after {time.monotonic() - wall0:.2f} s: {reason}"
                + (f"; log {a.log}" if a.log else ""))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
