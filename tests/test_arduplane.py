"""The link client against the real autopilot: ArduPlane SITL in a private network namespace.

The drivers (``_...`` functions) run inside the namespace next to ArduPlane
(see tests/arduplane.py); the tests check what they return.
"""

from __future__ import annotations

import arduplane  # tests/arduplane.py
import pytest

_SKIP = arduplane.skip_reason()
pytestmark = [pytest.mark.arduplane, pytest.mark.skipif(_SKIP is not None, reason=_SKIP or "")]

N_ITEMS = 200


def _mission(n: int, home_e7: tuple[int, int], do_frame: int = 0):
    """Home, NAV_TAKEOFF, DO_CHANGE_SPEED (in ``do_frame``), waypoints with acceptance radii, NAV_LOITER_UNLIM: n items."""
    from mavplan.mission_item import MissionItem

    lat, lon = home_e7
    items = [MissionItem(seq=0, frame=0, command=16, x=lat, y=lon, z=920.0),
             MissionItem(seq=1, frame=3, command=22, param1=15.0, x=lat + 2000, y=lon + 3500, z=120.0),
             MissionItem(seq=2, frame=do_frame, command=178, param1=0.0, param2=18.0, param3=-1.0)]
    for i in range(3, n - 1):  # a zig-zag eastwards, ~400 m per leg, values exact in float32
        items.append(MissionItem(seq=i, frame=6, command=16, param2=float(60 + i % 90),
                                 x=lat + 3600 * (i % 2), y=lon + 4100 * i, z=100.0 + 0.5 * (i % 40)))
    items.append(MissionItem(seq=n - 1, frame=6, command=17, param3=80.0, x=lat, y=lon + 4100 * n, z=120.0))
    return items


def _upload_and_read_back(sitl, n: int, do_frame: int = 0) -> dict:
    from mavplan.errors import LinkError
    from mavplan.link.client import LinkOptions, MissionClient
    from mavplan.link.compare import mission_differences
    from mavplan.link.transport import MavlinkTransport

    lat, lon = round(sitl.home[0] * 1e7), round(sitl.home[1] * 1e7)
    items = _mission(n, (lat, lon), do_frame)
    out: dict = {"sent": len(items)}
    with MavlinkTransport(sitl.connect) as tr:
        client = MissionClient(tr, LinkOptions(heartbeat_timeout_s=30.0))
        try:
            out["target"] = list(client.wait_heartbeat())
            report = client.upload(items)  # verify=True: reads back and compares
            out["report"] = report.as_dict()
            got = client.download()
        except LinkError as exc:
            out["error"] = f"{type(exc).__name__}: {exc}"
            return out
    out["got"] = len(got)
    out["differences"] = mission_differences(items, got)
    out["home_back"] = [got[0].seq, got[0].command, got[0].frame, got[0].x, got[0].y]
    out["frames_back"] = sorted({g.frame for g in got[1:]})
    out["frames_sent"] = sorted({s.frame for s in items[1:]})
    out["commands_back"] = [g.command for g in got[:3]] + [got[-1].command]
    return out


def test_upload_200_items_and_read_them_back():
    r = arduplane.run_driver(__file__, "_upload_and_read_back", {"n": N_ITEMS}, timeout_s=240.0)
    assert "error" not in r, r.get("error")
    assert r["target"] == [1, 1]
    assert r["report"]["verified"] and r["report"]["result"] == "MAV_MISSION_ACCEPTED"
    assert r["report"]["items"] == N_ITEMS
    # ArduPlane asks with the float MISSION_REQUEST for every item
    assert r["report"]["legacy_requests"] >= N_ITEMS - 1
    assert r["got"] == N_ITEMS and r["differences"] == []
    # item 0 comes back as ArduPlane's own home (absolute frame), not what was sent
    seq, command, frame, lat_e7, lon_e7 = r["home_back"]
    assert (seq, command, frame) == (0, 16, 0)
    assert abs(lat_e7 - round(arduplane.HOME[0] * 1e7)) < 100 and abs(lon_e7 - round(arduplane.HOME[1] * 1e7)) < 100
    # frames come back as the non-INT ones (6 -> 3), which the compare treats as equal; the DO_ item in 0
    assert r["frames_sent"] == [0, 3, 6] and r["frames_back"] == [0, 3]
    assert r["commands_back"] == [16, 22, 178, 17]


@pytest.mark.xfail(strict=True, reason="ArduPlane answers frame 0 (MAV_FRAME_GLOBAL) for a DO_ item whatever frame "
                   "was sent (here 2, MAV_FRAME_MISSION, as QGC writes it) and mavplan.link.compare compares frames "
                   "of items without a location; remove this mark when the compare ignores them")
def test_do_item_in_mission_frame_verifies():
    r = arduplane.run_driver(__file__, "_upload_and_read_back", {"n": 10, "do_frame": 2}, timeout_s=120.0)
    assert "error" not in r, r.get("error")
