"""Benchmark: the cost of MCAP logging.

    python bench/bench_logging.py [--repeat N] [--scenario paper_circle]

1. Messages per second written by McapLog (13-float records like /truth): JSON series,
   CDR series, write_pose (FrameTransform + PoseInFrame), against the mcap package's
   Writer with the same JSON text.
2. Slowdown of a closed-loop run with logging on against off (goal < 20%): wall time of
   sitl.runner.run, best of N interleaved repeats, FLCT and PID; logging as the runner does
   it (CDR series and the pose channels at 20 Hz), and with JSON series instead.
   slowdown = wall(log on) / wall(log off) - 1.
3. Flush cadence: file size and number of chunks of one run at flush periods 0.25, 0.5
   (the default), 1 s and never (chunks closed at the chunk size only). SIGKILL loss is
   measured by tests/test_mcap_crash.py (a child process killed mid-run).
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sitl.runner as runner  # noqa: E402

ESTIMATOR = ["truth"]  # set from --estimator
from companion.mcaplog import McapLog  # noqa: E402
from sitl import scenario  # noqa: E402

FIELDS = ("x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "psi_dot_rps", "omega1_rps", "omega2_rps",
          "fan_rpm", "dp_pa", "fn1_n", "fn2_n")
VALUES = [v * 1.000000123456789 for v in (1.234, 2.345, 0.3, 0.1, 0.01, 0.2, 3.3, 3.4, 12000.5, 1500.2, 20.1, 20.2)]


def msgs_per_s(d: Path, n: int) -> dict[str, float]:
    out = {}
    for enc in ("json", "cdr"):
        log = McapLog(d / f"w_{enc}.mcap", encoding=enc, sigterm=False)
        log.channel("/truth", FIELDS)
        t0 = time.perf_counter()
        for i in range(n):
            log.write("/truth", i * 0.02, VALUES)  # 50 Hz: a chunk every 25 messages
        log.close()
        out[f"McapLog {enc}"] = n / (time.perf_counter() - t0)
    log = McapLog(d / "w_pose.mcap", sigterm=False, pose_period_s=0.0)
    t0 = time.perf_counter()
    for i in range(n // 2):
        log.write_pose(i * 0.02, 1.0 + 1e-6 * i, 2.0, 0.1)
    log.close()
    out["McapLog write_pose (2 msgs)"] = 2 * (n // 2) / (time.perf_counter() - t0)

    from mcap.writer import CompressionType, Writer
    with open(d / "w_mcap.mcap", "wb") as f:
        w = Writer(f, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        w.start()
        sid = w.register_schema("t", "jsonschema", b"{}")
        cid = w.register_channel("/truth", "json", sid)
        tmpl = "{" + ",".join(f'"{k}":%r' for k in ("t_s",) + FIELDS) + "}"
        t0 = time.perf_counter()
        next_flush = 1.0
        for i in range(n):
            t = i * 0.02
            ns = int(t * 1e9)
            w.add_message(cid, ns, (tmpl % (t, *VALUES)).encode(), ns)
            if t >= next_flush:
                w.flush()
                next_flush = t + 1.0
        w.finish()
        out["mcap.Writer json"] = n / (time.perf_counter() - t0)
    return out


def slowdown(name: str, repeat: int) -> list[tuple[str, str, float, float]]:
    scn = scenario.load(name)
    # The runner logs CDR series plus the pose at 20 Hz; 'json' forces JSON series instead.
    modes = {"off": None, "runner": McapLog,
             "json": lambda path, **kw: McapLog(path, **{**kw, "encoding": "json"})}
    rows = []
    runner.run(scenario.load("paper_straight"), keep_series=False)  # numba cache, imports
    with tempfile.TemporaryDirectory() as d:
        for ctrl in ("flct", "pid"):
            p = scn.make_params().replace(controller=ctrl, estimator=ESTIMATOR[0])
            best = {m: math.inf for m in modes}
            for _ in range(repeat):
                for mode, cls in modes.items():
                    runner.McapLog = cls or McapLog
                    path = None if cls is None else Path(d) / "b.mcap"
                    wall = runner.run(scn, p, mcap_path=path, keep_series=False).metrics["wall_time_s"]
                    best[mode] = min(best[mode], wall)
            runner.McapLog = McapLog
            for mode in modes:
                rows.append((ctrl, mode, best[mode], best[mode] / best["off"] - 1.0))
    return rows


def flush_sizes(name: str) -> list[tuple[str, int, int]]:
    scn = scenario.load(name)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for period in (0.25, 0.5, 1.0, math.inf):
            runner.McapLog = functools.partial(McapLog, flush_period_s=period)
            path = Path(d) / "f.mcap"
            runner.run(scn, scn.make_params().replace(estimator=ESTIMATOR[0]), mcap_path=path, keep_series=False)
            from companion.mcap_recover import read_log
            from mcap.reader import make_reader
            with open(path, "rb") as f:
                chunks = make_reader(f).get_summary().statistics.chunk_count
            assert not read_log(path).truncated
            rows.append((f"{period:g} s" if math.isfinite(period) else "never", path.stat().st_size, chunks))
        runner.McapLog = McapLog
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default="paper_circle")
    ap.add_argument("--messages", type=int, default=100_000)
    ap.add_argument("--estimator", default="truth", choices=("truth", "ekf"),
                    help="what the controllers see in the closed-loop runs (truth: the fastest "
                         "loop, so logging weighs most)")
    a = ap.parse_args()
    ESTIMATOR[0] = a.estimator
    with tempfile.TemporaryDirectory() as d:
        print(f"1. messages per second ({a.messages} records of 13 floats, a chunk every 0.5 s at 50 Hz)")
        for k, v in msgs_per_s(Path(d), a.messages).items():
            print(f"   {k:30s} {v / 1000:7.1f} k msg/s  ({1e6 / v:5.2f} us/msg)")
    print(f"\n2. closed-loop slowdown, {a.scenario}, best of {a.repeat} (goal < 20%)")
    print(f"   {'ctrl':5s} {'logging':10s} {'wall s':>8s} {'slowdown':>9s}")
    for ctrl, mode, wall, slow in slowdown(a.scenario, a.repeat):
        print(f"   {ctrl:5s} {mode:10s} {wall:8.3f} {'' if mode == 'off' else f'{slow * 100:8.1f}%':>9s}")
    print(f"\n3. flush period against file size ({a.scenario}, JSON, 50 Hz)")
    rows = flush_sizes(a.scenario)
    base = rows[-1][1]
    for label, size, chunks in rows:
        print(f"   {label:8s} {size / 1024:8.1f} KiB  {chunks:4d} chunks  {(size / base - 1) * 100:+5.1f}%")


if __name__ == "__main__":
    main()
