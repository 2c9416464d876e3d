"""NLink parser throughput: frames per second decoded from a byte stream.

    .venv/bin/python bench/bench_nlink.py [--frames 20000] [--chunk 256] [--noise 0.1]

Streams TagFrame0 and NodeFrame2 (4 anchors) frames, with a share of random garbage between
them, fed in chunks of --chunk bytes (a serial read); prints frames/s and MB/s per kind, and
what 921600 baud needs (about 720 TagFrame0/s at most on the wire).
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.drivers import nlink  # noqa: E402


def stream(kind: str, n: int, noise: float, rng: random.Random) -> bytes:
    out = []
    for k in range(n):
        if kind == "tag":
            f = nlink.TagFrame0(1, 2, (1.0 + k * 1e-3, 2.0, 0.0), (0.1, 0.0, 0.0), (1.0,) * 8, (0.0,) * 3,
                                (0.0, 0.0, 9.8), (0.0, 0.0, 90.0), (1.0, 0.0, 0.0, 0.0), k, k, (0.05,) * 3, 4.9)
            out.append(nlink.encode_tag_frame0(f))
        else:
            f = nlink.NodeFrame2(2, 1, k, (0.05,) * 3, (1.0 + k * 1e-3, 2.0, 0.0), (0.1, 0.0, 0.0), (0.0,) * 3,
                                 (0.0, 0.0, 9.8), (0.0, 0.0, 90.0), (1.0, 0.0, 0.0, 0.0), k, 4.9,
                                 [nlink.NodeRange(1, j, 3.0, -85.0, -80.0, k) for j in range(4)])
            out.append(nlink.encode_node_frame2(f))
        if noise and rng.random() < noise:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64))))
    return b"".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--chunk", type=int, default=256)
    ap.add_argument("--noise", type=float, default=0.1, help="share of frames followed by garbage")
    a = ap.parse_args(argv)
    rng = random.Random(0)
    for kind in ("tag", "node2"):
        data = stream(kind, a.frames, a.noise, rng)
        best, got = float("inf"), 0
        for _ in range(3):
            p = nlink.NLinkParser()
            t0 = time.perf_counter()
            got = 0
            for i in range(0, len(data), a.chunk):
                got += len(p.feed(data[i:i + a.chunk]))
            best = min(best, time.perf_counter() - t0)
        print(f"{kind:6s}: {got} frames decoded of {a.frames} ({len(data) / 1e6:.2f} MB, chunk {a.chunk} B): "
              f"{got / best:,.0f} frames/s, {len(data) / best / 1e6:.1f} MB/s, bad checksum {p.bad_checksum}")
    print("921600 baud carries at most 92160 B/s: 720 TagFrame0/s or 536 NodeFrame2 (4 anchors)/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
