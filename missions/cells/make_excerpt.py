"""Writes excerpt.csv: SYNTHETIC rows in the OpenCelliD / Mozilla Location Service export format.

Not a survey of real cells: masts invented around Tumakuru, Gubbi and the
villages between them (the geography of ../latlon.yaml), with the mix a
real export has: several radio types and sectors per mast (positions
scattered by a few metres, as the export's estimates are), ranges that
vary, one missing and one absurd range, cells far from the route, a few
with a single sample.  Seeded: running it again writes the same file.

    python missions/cells/make_excerpt.py
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

HEADER = "radio,mcc,net,area,cell,unit,lon,lat,range,samples,changeable,created,updated,averageSignal"
# (name, lat, lon, masts, spread_m, (range lo, hi) m)
PLACES = [
    ("Tumakuru", 13.3400, 77.1050, 14, 2500.0, (1200.0, 3500.0)),
    ("Gubbi", 13.3125, 76.9430, 5, 900.0, (1500.0, 3500.0)),
    ("Hebbur road", 13.3717, 77.0660, 2, 300.0, (3000.0, 3800.0)),
    ("Nittur road", 13.3627, 77.0125, 2, 300.0, (3000.0, 3800.0)),
    ("Kora", 13.2850, 77.0310, 1, 200.0, (2500.0, 3200.0)),
    # outside the corridor: kept out by the corridor test
    ("Sira road", 13.5800, 77.0500, 3, 800.0, (2000.0, 4000.0)),
    ("Kunigal road", 13.0800, 77.0200, 3, 800.0, (2000.0, 4000.0)),
]
RADIOS = ("GSM", "UMTS", "LTE", "NR")
NET = {"GSM": 10, "UMTS": 10, "LTE": 45, "NR": 45}


def main() -> None:
    rng = np.random.default_rng(7)
    rows = []
    cell = 20_481
    for _name, lat0, lon0, masts, spread, (lo, hi) in PLACES:
        m_per_deg_lon = 111_320.0 * math.cos(math.radians(lat0))
        for _ in range(masts):
            de, dn = rng.normal(0.0, spread / 2.0, 2).clip(-spread, spread)
            lat, lon = lat0 + dn / 110_574.0, lon0 + de / m_per_deg_lon
            radios = rng.choice(RADIOS, size=int(rng.integers(2, 5)), replace=False, p=[0.3, 0.2, 0.4, 0.1])
            area = int(rng.integers(1000, 9000))
            for radio in radios:
                for _sector in range(int(rng.integers(1, 4))):
                    je, jn = rng.normal(0.0, 8.0, 2)
                    r = rng.uniform(lo, hi) * (0.4 if radio == "NR" else 1.0)
                    samples = int(rng.integers(1, 300))
                    created = int(rng.integers(1_420_000_000, 1_650_000_000))
                    cid = cell * (256 if radio in ("LTE", "NR") else 1) + _sector
                    rows.append([radio, 404, NET[radio], area, cid, int(rng.integers(0, 504)),
                                 f"{lon + je / m_per_deg_lon:.6f}", f"{lat + jn / 110_574.0:.6f}", f"{r:.0f}",
                                 samples, 1, created, created + int(rng.integers(0, 200_000_000)), 0])
                cell += 1
    rows[3][8] = ""  # a cell without a range estimate
    rows[40][8] = "2500000"  # an absurd one
    out = pathlib.Path(__file__).with_name("excerpt.csv")
    out.write_text(HEADER + "\n" + "\n".join(",".join(str(v) for v in row) for row in rows) + "\n")
    print(f"wrote {out} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
