"""Time to upload and verify 100 and 700 mission items on loopback, clean and at 30% loss.

    python benchmarks/bench_link.py [--repeats 3] [--seed 1]

The stub runs in a thread; the lossy runs go through `LossyProxy` (30% drop
each way, 5% duplicates, 5% reordered, up to 2 ms delay).  The retry policy
is tuned for loopback (resend after 15 ms, 30 retries; the stub re-requests
after 20 ms); on a radio link the defaults (1 s) apply and times scale with
them.  Prints the median of the repeats and the ratio to the clean link
measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from mavplan.link.client import LinkOptions, MissionClient
from mavplan.link.lossy_proxy import Impairment, LossyProxy
from mavplan.link.protocol import RetryPolicy
from mavplan.link.transport import MavlinkTransport
from mavplan.mission.item import MissionItem
from sitl_stub import StubConfig, StubRunner

LOSSY = Impairment(drop=0.30, duplicate=0.05, reorder=0.05, delay_max_s=0.002)
OPTIONS = LinkOptions(heartbeat_timeout_s=5.0, retry=RetryPolicy(timeout_s=0.015, max_retries=30))


def mission(n: int, rng: np.random.Generator) -> list[MissionItem]:
    home = MissionItem(seq=0, frame=0, command=16, x=-353632610, y=1491652300, z=584.0)
    return [home] + [MissionItem(seq=i, frame=6, command=16, param2=30.0, x=int(rng.integers(-9e8, 9e8)),
                                 y=int(rng.integers(-1.8e9, 1.8e9)), z=float(rng.integers(0, 800)) / 4.0)
                     for i in range(1, n)]


def measure(n: int, lossy: bool, repeats: int, rng: np.random.Generator) -> dict:
    ground = MavlinkTransport("udpin:127.0.0.1:0")
    proxy = None
    target = ground.local_port()
    if lossy:
        proxy = LossyProxy(("127.0.0.1", target), LOSSY, LOSSY, np.random.default_rng(int(rng.integers(1 << 31))))
        proxy.start(600.0)
        target = proxy.port
    stub = StubRunner(f"udpout:127.0.0.1:{target}", StubConfig(request_retry_s=0.02, upload_timeout_s=2.0),
                      heartbeat_hz=20).start(600.0)
    rows = []
    try:
        client = MissionClient(ground, OPTIONS)
        client.wait_heartbeat()
        for _ in range(repeats):
            items = mission(n, rng)
            t0 = time.perf_counter()
            report = client.upload(items)
            total = time.perf_counter() - t0
            assert report.verified and stub.store.items == tuple(items)
            rows.append((report.upload_s, report.verify_s, total, report.resends))
    finally:
        stub.stop()
        if proxy is not None:
            proxy.stop()
        ground.close()
    return {
        "upload_s": statistics.median(r[0] for r in rows),
        "verify_s": statistics.median(r[1] for r in rows),
        "total_s": statistics.median(r[2] for r in rows),
        "resends": statistics.median(r[3] for r in rows),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(f"upload + verify (read-back) on 127.0.0.1, median of {args.repeats}")
    print(f"{'items':>6} {'link':>10} {'upload s':>9} {'verify s':>9} {'total s':>8} {'items/s':>8} "
          f"{'resends':>8} {'vs clean':>9}")
    for n in (100, 700):
        clean = None
        for lossy in (False, True):
            r = measure(n, lossy, args.repeats, rng)
            clean = clean or r["total_s"]
            print(f"{n:>6} {'30% loss' if lossy else 'clean':>10} {r['upload_s']:>9.3f} {r['verify_s']:>9.3f} "
                  f"{r['total_s']:>8.3f} {n / r['total_s']:>8.0f} {r['resends']:>8.0f} {r['total_s'] / clean:>8.1f}x")


if __name__ == "__main__":
    main()
