"""The emulated robot flies a mission: the devices emulated, the companion on its real drivers,
a ground station over MAVLink; its tracking on the truth beside the same mission on today's
simulated hardware (``make demo``'s path, sitl/mission_job.py).

    python -m sitl.devices_job [--robot examples/paper_robot_emulated.toml] [--plan paper_straight]
                               [--seed N] [--timeout S] [--no-compare] [--log PATH.mcap]

1. ``sitl devices --robot R`` (sitl/devices/emulator.py): the plant in real time behind the
   robot file's ports; the file's runtime directory (/tmp/wallclimb-emu) is moved to a private
   one, so two jobs do not share ports;
2. ``companion --robot R`` on those ports: it reports ready once every device has given a good
   reading (its start-up time is read from its output);
3. a ground station (sitl/mission_job.py's) uploads the plan, arms, starts it and follows it;
4. the companion, then the emulator, are stopped; the truth (the emulator's log) is put on the
   companion's time (both logs carry their host monotonic origin) and compared with the
   companion's reference, as mission_job does, then the same plan and seed are flown by
   ``mission_job`` (lockstep, simulated hardware) and the two sets of figures printed side by
   side with their ratios. The issue's target: within 10% on the truth. Both at a robot's
   speed, and both wait --settle s after the first heartbeat (SETTLE_S says why).
Each flight, the emulated one and the simulated one, is bounded by --timeout (wall time); both
processes are killed on any exit path. Stdout is one JSON document (the flights' progress and
mission_job's own printout go to stderr). Exit status 0 when the mission completed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from sitl import mission_job as mj

ROOT = mj.ROOT
EMULATED = ROOT / "examples" / "paper_robot_emulated.toml"
RUNTIME_DIR = "/tmp/wallclimb-emu"
#: both runs wait this long after the first heartbeat: the estimator converges before the
#: reference is set from it, as a robot's would while its operator readies the mission; without
#: it the lockstep run (time held while idle) starts its mission on an estimator of 0 s
SETTLE_S = 5.0
COMPARED = ("settling_time_s", "lateral_rms_m", "lateral_max_m", "heading_rms_deg", "lateral_rms_tail_m",
            "heading_rms_tail_deg")


class Tee(threading.Thread):
    """A child's stderr echoed and kept (lines), so the job can read what it said."""

    def __init__(self, stream, prefix: str) -> None:
        super().__init__(daemon=True)
        self.stream, self.prefix, self.lines = stream, prefix, []
        self.start()

    def run(self) -> None:
        for line in self.stream:
            self.lines.append(line.rstrip("\n"))
            print(f"{self.prefix}{line}", end="", file=sys.stderr, flush=True)

    def wait_for(self, pattern: str, deadline: float, proc: subprocess.Popen) -> re.Match | None:
        rx = re.compile(pattern)
        seen = 0
        while time.monotonic() < deadline and proc.poll() is None:  # bounded by the deadline
            while seen < len(self.lines):
                m = rx.search(self.lines[seen])
                seen += 1
                if m:
                    return m
            time.sleep(0.02)
        return next((m for line in self.lines if (m := rx.search(line))), None)


def relocate(robot: Path, runtime: Path) -> Path:
    """A copy of the robot file with its runtime directory moved to ``runtime``."""
    out = runtime / robot.name
    out.write_text(robot.read_text().replace(RUNTIME_DIR, str(runtime)))
    return out


def _origin(log: Path, name: str) -> float | None:
    from companion.mcap_recover import read_log
    try:
        md = read_log(log).metadata
    except Exception:
        return None
    for table in md.values():
        if name in table:
            return float(table[name])
    return None


def _fly_emulated(a, robot: Path, log: Path, comp_log: Path, tmp: Path, deadline: float) -> dict:
    from mission import plan as mp
    plan_path = mj.find_plan(a.plan)
    emu = comp = gcs = None
    res: dict = {"plan": plan_path.stem, "completed": False}
    try:
        emu = subprocess.Popen([sys.executable, "-m", "sitl.devices.emulator", "--robot", str(robot), "--seed",
                                str(a.seed), "--log", str(log)], stderr=subprocess.PIPE, text=True, cwd=ROOT)
        emu_out = Tee(emu.stderr, "")
        if emu_out.wait_for(r"sitl devices: ready", deadline, emu) is None:
            raise RuntimeError("the emulator did not start")
        gcs_port = mj.free_udp_port()
        t_comp = time.monotonic()
        comp = subprocess.Popen([sys.executable, "-m", "companion.cli", "--robot", str(robot), "--link",
                                 f"udpin:127.0.0.1:{gcs_port}", "--param-file", str(tmp / "params.json"),
                                 "--log", str(comp_log)], stderr=subprocess.PIPE, text=True, cwd=ROOT)
        comp_out = Tee(comp.stderr, "")
        m = comp_out.wait_for(r"every device ready in ([0-9.]+) s", deadline, comp)
        if m is None:
            raise RuntimeError("the companion did not report ready")
        res["companion_ready_s"] = float(m.group(1))
        res["companion_start_to_ready_wall_s"] = round(time.monotonic() - t_comp, 2)
        gcs = mj.Gcs(gcs_port)
        completed, wall, _pos = mj._fly(gcs, mp.load(plan_path), deadline, a.settle)
        res.update(completed=completed, mission_wall_s=round(wall, 2), items_reached=gcs.reached)
        timing = comp_out.wait_for(r"loop [0-9.]+ Hz of .*", min(deadline, time.monotonic() + 2.0), comp)
        if timing is not None:
            res["loop_timing"] = timing.group(0)
    except (RuntimeError, OSError) as e:
        print(f"devices_job: {e}", file=sys.stderr)
        res["error"] = str(e)
    finally:
        res["companion_exit"] = mj._stop(comp)
        res["emulator_exit"] = mj._stop(emu)
        if gcs is not None:
            gcs.conn.close()
    o_emu, o_comp = _origin(log, "monotonic_origin_s"), _origin(comp_log, "monotonic_origin_s")
    if o_emu is not None and o_comp is not None:
        res.update(mj._tracking(comp_log))
        res.update(mj._tracking_truth(log, comp_log, shift_s=o_emu - o_comp))
    return res


def _truth_figures(res: dict) -> tuple[dict, str | None]:
    """A run's truth figures ({} if it has none) and why, if its log was unreadable
    (mission_job's _tracking_truth then gives the text "unreadable: ...")."""
    v = res.get("tracking_truth_vs_reference", {})
    return (v, None) if isinstance(v, dict) else ({}, str(v))


def compare(emulated: dict, simulated: dict) -> dict:
    """Each truth figure of both runs and emulated / simulated; ``unreadable``: the run whose
    truth could not be read, and why."""
    (a, why_a), (b, why_b) = _truth_figures(emulated), _truth_figures(simulated)
    out = {}
    unreadable = {k: why for k, why in (("emulated", why_a), ("simulated", why_b)) if why is not None}
    if unreadable:
        out["unreadable"] = unreadable
    for k in COMPARED:
        x, y = a.get(k), b.get(k)
        ratio = round(x / y, 3) if isinstance(x, float) and isinstance(y, float) and y else None
        out[k] = {"emulated": x, "simulated": y, "ratio": ratio}
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", type=Path, default=EMULATED, help="an emulated robot file")
    ap.add_argument("--plan", default="paper_straight", help="a shipped plan (mission/plans) or a .plan file")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--log", help="the emulator's truth log (default runs/devices-PLAN-seedN.mcap)")
    ap.add_argument("--timeout", type=float, default=180.0,
                    help="wall-time bound of each flight, the emulated one and the simulated one (s)")
    ap.add_argument("--no-compare", action="store_true", help="do not fly the simulated mission beside it")
    ap.add_argument("--settle", type=float, default=SETTLE_S, metavar="S",
                    help=f"wall time after the first heartbeat before the upload, in both runs (default {SETTLE_S:g})")
    return ap


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    log = Path(a.log) if a.log else ROOT / "runs" / f"devices-{Path(a.plan).stem}-seed{a.seed}.mcap"
    log.parent.mkdir(parents=True, exist_ok=True)
    comp_log = log.with_name(log.stem + "-companion.mcap")
    comp_log.unlink(missing_ok=True)  # the companion never overwrites a log (companion/logchannels.py open_log)
    t0 = time.monotonic()
    with contextlib.redirect_stdout(sys.stderr):  # mission_job's printout (its result too) is progress
        with tempfile.TemporaryDirectory(prefix="wallclimb-emu-") as tmp:
            robot = relocate(a.robot, Path(tmp))
            res = _fly_emulated(a, robot, log, comp_log, Path(tmp), t0 + a.timeout)
        res["job_wall_s"] = round(time.monotonic() - t0, 2)
        result = {"emulated": res}
        if not a.no_compare:
            sim_log = log.with_name(log.stem.replace("devices-", "mission-") + ".mcap")
            _ok, sim = mj.run(mj.build_parser().parse_args([
                "--plan", a.plan, "--seed", str(a.seed), "--speedup", "1", "--settle", str(a.settle),
                "--log", str(sim_log), "--timeout", str(a.timeout)]))
            result["simulated"] = sim
            result["truth_emulated_vs_simulated"] = compare(res, sim)
    print(json.dumps(result, indent=1))
    return 0 if res.get("completed") else 1


if __name__ == "__main__":
    os.environ.setdefault("MAVLINK20", "1")
    sys.exit(main())
