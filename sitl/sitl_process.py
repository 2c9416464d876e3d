"""SITL as its own process: the plant and sensor models behind a MAVLink lockstep link.

    python -m sitl.sitl_process [--port 14560] [--scenario NAME | --start X,Y,PSI_DEG]
        [--seed N] [--speedup 1|N|0|max] [--log PATH.mcap] [--timeout 2.0]
        [--connect-timeout 30] [--duration S] [--spin-us US] [--config FILE] [--set name=value ...]

It binds UDP 127.0.0.1:PORT, waits for the companion's HEARTBEAT (companion/hw_hil.py), then
repeats: send the observation at hardware time t (the sensor records that arrived by t, the
truth), wait for the HIL_ACTUATOR_CONTROLS answering t, hold those commands over the plant
steps of one control period, t += dt. Nothing advances without the companion's answer, so a
run is repeatable whatever the machines' load: the same seed and parameters give the same
log. ``--speedup 1`` paces the observations on the wall clock (a robot's time); ``0``/``max``
runs as fast as the two processes answer; N paces at N x real time.

Defined ends (each closes the MCAP log, with a run-end event saying why, exit status 0):
the companion says goodbye (HEARTBEAT system_status MAV_STATE_POWEROFF), the companion is
silent (neither an answer nor a HEARTBEAT) for ``--timeout`` s of wall time (killed, hung), ``--duration`` of sim time is reached,
a plant event ends the run (detached, tipped, slid: STATUSTEXT to the companion first), or
SIGINT/SIGTERM. No companion within ``--connect-timeout``: exit status 3, no log.

Why these messages. PX4's simulator interface is the ecosystem's convention: HIL_SENSOR for
the IMU and the pressure sensors (fields_updated says which fields a message carries, so one
message is one sensor record with its own time_usec), HIL_ACTUATOR_CONTROLS for the commands
(time_usec echoes the observation it answers, which is what makes it a lockstep). Where PX4's
messages carry a geodetic position or integer velocities, they do not fit a robot on a wall:
HIL_GPS and HIL_STATE_QUATERNION quantise velocity to 1 cm/s and position to 1e-7 deg of a
latitude that does not exist here. So:
  - the UWB tag (a position in the wall frame) is VISION_POSITION_ESTIMATE (float32 x, y;
    covariance[0] = sigma^2, NaN when the tag gives none), its velocity VISION_SPEED_ESTIMATE
    with the same usec (only when the tag gives one): how ArduPilot and PX4 take an external
    local-frame position;
  - the IMU's own heading goes as the horizontal field of HIL_SENSOR (xmag, ymag) =
    (cos psi, -sin psi): what a compass would report, decoded as atan2(-ymag, xmag);
  - the sprocket encoders' speeds are WHEEL_DISTANCE distance[0..1] (rad/s, float64):
    WHEEL_DISTANCE is the common message with per-wheel values; we carry the encoder driver's
    output (a speed over the last sample interval) rather than a distance, so the estimator
    sees exactly the record the in-process runner gives it;
  - the truth (for truth-mode control, metrics and the companion's view of a run) is
    ODOMETRY: float32 local-frame pose (q = yaw about the wall normal) and body twist; it is
    the last message of an observation, so it also ends the step; the true chamber pressure
    is HIL_SENSOR id 1 (diff_pressure).
The codec is sitl/hil_codec.py; the in-process runner (sitl/runner.py, same plant, sensors and
seeds) passes its records and commands through the same codec, so both paths give the
estimator the same numbers and the metrics agree to the float32 of the truth
(tests/test_sitl_process.py).
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import socket
import sys
import time
import tomllib
from pathlib import Path


os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.hw_hil import HIL_DIFF_PRESSURE, NAN21, SYSID_SITL, default_spin_s, us  # noqa: E402
from companion.mcaplog import McapLog  # noqa: E402
from companion.params import Params  # noqa: E402
from mission.reference import Pose  # noqa: E402
from sitl.hil_codec import encode_record  # noqa: E402
from sitl.plant_truth import split_assignments, truth_params  # noqa: E402
from sitl.world import TRUTH_FIELDS, SimWorld  # noqa: E402

CMD_FIELDS = ("omega1_cmd_rps", "omega2_cmd_rps", "fan_cmd_rpm")
EXIT_NO_COMPANION = 3


class Interrupted(Exception):
    """Raised by the SIGINT/SIGTERM handler to leave a blocking wait at once."""


def load_params(args) -> tuple[Params, tuple[float, float, float], str, Params]:
    """The world's parameters, the start pose, the run's name, and the controllers' belief
    (which sets the starting suction; ``--set plant.NAME=V`` makes the world differ)."""
    p = Params()
    scn = None
    if args.config:
        with open(args.config, "rb") as f:
            data = tomllib.load(f)
        data.pop("companion", None)
        p = Params.from_mapping(data)
    start = (1.0, 1.0, math.pi / 2)
    name = "sitl"
    if args.scenario:
        from sitl.scenario import load
        scn = load(args.scenario)
        p = scn.make_params(p)
        start = (scn.initial.x_m, scn.initial.y_m, scn.initial.psi_rad)
        name = scn.name
    if args.start:
        x, y, psi = (float(v) for v in args.start.split(","))
        start = (x, y, math.radians(psi))
    sets = list(args.sets)
    if args.seed is not None:
        sets.append(f"seed={args.seed}")
    belief_sets, plant = split_assignments(sets)
    belief = p.with_assignments(belief_sets)
    truth = truth_params(belief, {**(scn.plant if args.scenario else {}), **plant})
    return truth, start, name, belief


class SitlServer:
    """The simulator loop (also usable in-process by tests: ``SitlServer(...).serve()``)."""

    def __init__(self, p: Params, start=(1.0, 1.0, math.pi / 2), *, port: int = 14560,
                 speedup: float = 0.0, log_path: str | Path | None = None, timeout_s: float = 2.0,
                 connect_timeout_s: float = 30.0, duration_s: float | None = None, name: str = "sitl",
                 spin_s: float | None = None, say=lambda s: print(f"sitl: {s}", file=sys.stderr, flush=True),
                 belief: Params | None = None) -> None:
        self.p, self.start, self.speedup = p, start, speedup
        self.timeout_s, self.connect_timeout_s, self.duration_s = timeout_s, connect_timeout_s, duration_s
        self.say, self.name, self.log_path = say, name, log_path
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.port = self.sock.getsockname()[1]
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=SYSID_SITL, srcComponent=mavlink.MAV_COMP_ID_USER1)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.peer = None
        self.spin_s = default_spin_s() if spin_s is None else spin_s  # busy-poll before select()
        self._stop = False
        self.steps = 0
        self.end_reason = ""

        # the real wire rounds what crosses it: the world's own codec is off
        self.world = SimWorld(p, Pose(*start), wire=False, belief=belief)
        self.plant, self.sensors = self.world.plant, self.world.sensors
        self.cmd = self.world.cmd
        self.log_every = max(1, int(round(p.ctrl_rate_hz / p.log_rate_hz)))

    def stop(self, *_a) -> None:
        self._stop = True

    def on_signal(self, signum, frame) -> None:
        if self._stop:
            return  # a second signal while the log closes: let it finish
        self._stop = True
        raise Interrupted(signum)

    def _send_all(self, msgs) -> None:
        # one datagram per observation: the messages concatenated (well under 64 KiB)
        data = b"".join(m.pack(self.mav) for m in msgs)
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            pass

    def _recv(self, timeout_s: float) -> list:
        """Messages that arrive within timeout_s (returns at the first datagram)."""
        spin_end = time.monotonic() + min(self.spin_s, timeout_s)
        for _ in range(100000):  # busy-wait briefly (a lockstep answer comes within ~0.1 ms)
            try:
                data, addr = self.sock.recvfrom(65536)
                return [(m, addr) for m in self.rx.parse_buffer(data) or ()] + self._drain()
            except BlockingIOError:
                if time.monotonic() >= spin_end:
                    break
                os.sched_yield()  # busy-wait, but hand the CPU to anyone runnable (companion/hw_hil.py)
            except OSError:
                break
        if not select.select([self.sock], [], [], max(0.0, timeout_s))[0]:
            return []
        return self._drain()

    def _drain(self) -> list:
        out = []
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, OSError):
                break
            for m in self.rx.parse_buffer(data) or ():
                out.append((m, addr))
        return out

    def _observation(self, tr, recs) -> list:
        msgs = []
        for r in recs:
            msgs += encode_record(r)
        t = us(tr.t_s)
        msgs.append(mavlink.MAVLink_hil_sensor_message(t, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, tr.dp_pa / 100.0,
                                                       0.0, 0.0, HIL_DIFF_PRESSURE, 1))
        h = 0.5 * tr.psi_rad
        msgs.append(mavlink.MAVLink_odometry_message(
            t, mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD, tr.x_m, tr.y_m, 0.0,
            [math.cos(h), 0.0, 0.0, math.sin(h)], tr.vx_mps, tr.vy_mps, 0.0, 0.0, 0.0, tr.psi_dot_rps,
            NAN21, NAN21, 0, mavlink.MAV_ESTIMATOR_TYPE_UNKNOWN, 100))
        return msgs

    def serve(self) -> int:
        rc = self._wait_for_companion()
        if rc is not None:
            return rc
        log = self._open_log()
        self.say(f"companion at {self.peer[0]}:{self.peer[1]}; lockstep at "
                 f"{'max speed' if not self.speedup else f'{self.speedup:g}x real time'}")
        wall0 = time.monotonic()
        reason = "stopped"
        try:
            reason = self._lockstep(log, wall0)
        except Interrupted as e:
            reason = f"signal {e.args[0]}"
        finally:
            self._end(log, reason, wall0)
        return 0

    def _wait_for_companion(self) -> int | None:
        """Wait for the companion's HEARTBEAT (it becomes the peer); the exit status when
        the run ends before it starts (no companion in time, or stopped), else None."""
        deadline = time.monotonic() + self.connect_timeout_s
        while self.peer is None and not self._stop:  # bounded by connect_timeout_s
            if time.monotonic() >= deadline:
                self.say(f"no companion within {self.connect_timeout_s:.0f} s: exiting")
                self.sock.close()
                return EXIT_NO_COMPANION
            for m, addr in self._recv(min(0.2, deadline - time.monotonic())):
                if m.get_type() == "HEARTBEAT" and m.system_status != mavlink.MAV_STATE_POWEROFF:
                    self.peer = addr
        if self.peer is None:
            self.sock.close()
            return 0
        return None

    def _open_log(self) -> McapLog | None:
        if not self.log_path:
            return None
        log = McapLog(self.log_path)
        log.metadata("run", {"scenario": self.name, "process": "sitl", "speedup": str(self.speedup),
                             "seed": str(self.p.seed)})
        log.metadata("params", self.p.as_dict())
        log.channel("/truth", TRUTH_FIELDS)
        log.channel("/commands", CMD_FIELDS)
        log.event(0.0, f"sitl start: {self.name}")  # no ports: the same seed gives the same log
        return log

    def _lockstep(self, log: McapLog | None, wall0: float) -> str:
        """Observation, answer, plant steps, until a defined end; returns why it ended."""
        p = self.p
        ctrl_dt = 1.0 / p.ctrl_rate_hz
        pace0 = wall0  # the wall time sim time 0 is paced from (moves on after a hold)
        seen: set[str] = set()
        tr = self.plant.truth()
        obs = self._observation(tr, self.sensors.poll(tr))
        k = 0
        while not self._stop:
            t = tr.t_s
            if self.speedup:
                lag = pace0 + t / self.speedup - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
            self._send_all(obs)
            if log and k % self.log_every == 0:
                log.write("/truth", t, [getattr(tr, f) for f in TRUTH_FIELDS])
                log.write_pose(t, tr.x_m, tr.y_m, tr.psi_rad)
            if self.duration_s is not None and t >= self.duration_s - 1e-9:
                return f"duration {self.duration_s:g} s reached"  # the last observation sent
            answered, bye = self._await_answer(t, obs)
            if bye:
                return "companion said goodbye"
            if answered is None:
                return "stopped" if self._stop else f"companion silent for {self.timeout_s:g} s"
            if self.speedup:
                # a companion holding time still (idle, companion/app.py) or slow: pace on
                # from now rather than run unpaced to catch up
                behind = time.monotonic() - (pace0 + (t + ctrl_dt) / self.speedup)
                if behind > 0.1:
                    pace0 += behind
            self._step(answered.controls, t, k, log)
            k += 1
            self.steps = k
            tr = self.plant.truth()
            ended = self._plant_events(tr, seen, log)
            if ended:
                return ended
            obs = self._observation(tr, self.sensors.poll(tr))
        return "stopped"

    def _await_answer(self, t: float, obs: list):
        """(the HIL_ACTUATOR_CONTROLS answering the observation at t or None, whether the
        companion said goodbye). None after ``timeout_s`` of silence: an answer to an older
        observation resends this one, a HEARTBEAT (alive, or reconnecting) restarts the wait."""
        t_us, answered, bye = us(t), None, False
        silent_until = time.monotonic() + self.timeout_s
        while answered is None and not bye and not self._stop:  # bounded by timeout_s
            left = silent_until - time.monotonic()
            if left <= 0:
                break
            for m, addr in self._recv(left):
                name = m.get_type()
                if name == "HIL_ACTUATOR_CONTROLS":
                    if m.time_usec == t_us:
                        answered = m
                    elif m.time_usec < t_us:
                        self._send_all(obs)  # our observation was lost: send it again
                elif name == "HEARTBEAT":
                    if m.system_status == mavlink.MAV_STATE_POWEROFF:
                        bye = True
                    else:  # alive (it may be holding time still while idle), or reconnecting
                        self.peer = addr
                        silent_until = time.monotonic() + self.timeout_s
                        self._send_all(obs)
        return answered, bye

    def _step(self, c, t: float, k: int, log: McapLog | None) -> None:
        """Hold the commands ``c`` (HIL_ACTUATOR_CONTROLS controls: omega1, omega2, fan and
        the period, 0 for one control period) over the plant steps of that period."""
        self.cmd = (c[0], c[1], c[2])
        dt = c[3] if c[3] > 0 else 1.0 / self.p.ctrl_rate_hz
        n = max(1, int(round(dt * self.p.plant_rate_hz)))
        if log and k % self.log_every == 0:
            log.write("/commands", t, self.cmd)
        self.plant.step(self.cmd[0], self.cmd[1], self.cmd[2], n)

    def _plant_events(self, tr, seen: set[str], log: McapLog | None) -> str | None:
        """Report the plant events not seen yet (log, STATUSTEXT); when there are any, send
        the final truth and return the reason the run ends."""
        new = [(nm, te) for nm, te in self.plant.events.items() if nm not in seen]
        for nm, te in new:
            seen.add(nm)
            if log:
                log.event(te, f"plant event: {nm}", "error")
            self._send_all([mavlink.MAVLink_statustext_message(
                mavlink.MAV_SEVERITY_CRITICAL, f"plant event: {nm}".encode())])
        if new:
            self._send_all(self._observation(tr, []))
            return f"ended by {new[0][0]}"
        return None

    def _end(self, log: McapLog | None, reason: str, wall0: float) -> None:
        wall = time.monotonic() - wall0
        self.end_reason = reason
        t_end = self.plant.truth().t_s
        if log:
            log.event(t_end, f"run end: {reason}")
            log.close()
        self.sock.close()
        self.say(f"run end at t = {t_end:.2f} s after {wall:.2f} s ({t_end / wall if wall > 0 else 0:.1f}x): "
                 f"{reason}" + (f"; log {self.log_path}" if self.log_path else ""))


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sitl-serve", description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=14560, help="UDP port on 127.0.0.1 (0: any; printed)")
    ap.add_argument("--scenario", help="a shipped scenario or .toml: its parameters and start pose")
    ap.add_argument("--start", help="start pose X_M,Y_M,PSI_DEG (default 1,1,90 or the scenario's)")
    ap.add_argument("--seed", type=int, help="the sensor models' seed (parameter 'seed')")
    ap.add_argument("--speedup", default="1", help="1 = real time, N = N x, 0 or max = as fast as lockstep allows")
    ap.add_argument("--log", help="MCAP log of the truth and commands")
    ap.add_argument("--timeout", type=float, default=2.0,
                    help="companion silence (s, wall) that ends the run; above 0.25 s, the period of "
                         "the HEARTBEATs an idle companion sends while it holds time still")
    ap.add_argument("--connect-timeout", type=float, default=30.0, help="wait this long for the companion")
    ap.add_argument("--duration", type=float, help="end after this much sim time (s)")
    ap.add_argument("--spin-us", type=float, help="busy-poll the socket this long (us) before sleeping in "
                    "each lockstep wait (default: 500 with two or more CPUs, else 0; companion/hw_hil.py "
                    "default_spin_s says why)")
    ap.add_argument("--config", type=Path, help="TOML parameter file (as the companion's)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        p, start, name, belief = load_params(args)
    except (OSError, ValueError, tomllib.TOMLDecodeError) as e:
        print(f"sitl: {e}", file=sys.stderr)
        return 2
    speedup = 0.0 if str(args.speedup).lower() in ("0", "max") else float(args.speedup)
    srv = SitlServer(p, start, port=args.port, speedup=speedup, log_path=args.log, timeout_s=args.timeout,
                     connect_timeout_s=args.connect_timeout, duration_s=args.duration, name=name,
                     spin_s=None if args.spin_us is None else max(0.0, args.spin_us) * 1e-6, belief=belief)
    signal.signal(signal.SIGINT, srv.on_signal)
    signal.signal(signal.SIGTERM, srv.on_signal)
    print(f"sitl: listening on 127.0.0.1:{srv.port}", file=sys.stderr, flush=True)
    return srv.serve()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
