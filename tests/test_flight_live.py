"""A live flight over real UDP on 127.0.0.1: upload, arm, AUTO, MISSION_ITEM_REACHED in order, ends near G."""

from __future__ import annotations

import json
import socket

from mavplan.cli import main
from mavplan.fly import FlightOutcome, check_outcome
from mavplan.link.client import LinkOptions, MissionClient
from mavplan.link.transport import MavlinkTransport
from mavplan.mission import mission_items
from mavplan.model.params import ModelParams
from mavplan.sim import O_ARRIVAL_STEP, O_GOAL_MISS, FlightModel, flight_plan_from_items, fly_record
from sitl_stub import StubConfig, StubRunner
from sitl_stub.flying import PLANE_MODE_AUTO, FlightOptions, FlyingVehicle, flight_key

from fixed_plan import PLAN_WAYPOINTS, fixed_plan_scenario  # tests/fixed_plan.py


def test_live_flight_over_udp(capsys):
    scenario = fixed_plan_scenario()
    items = mission_items(scenario, PLAN_WAYPOINTS)
    vehicle = FlyingVehicle(scenario, FlightOptions(speedup=1000.0, telemetry_hz=20.0, seed=3))
    transport = MavlinkTransport("udpin:127.0.0.1:0")
    port = transport.local_port()
    stub = StubRunner(f"udpout:127.0.0.1:{port}", StubConfig(), vehicle, heartbeat_hz=20.0)
    stub.start(duration_s=60.0)
    try:
        report = MissionClient(transport, LinkOptions(heartbeat_timeout_s=5.0)).upload(items, verify=True)
        assert report.verified
        transport.close()
        # `mavplan fly` itself: arm, AUTO, MISSION_START, follow, report (--json)
        code = main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--timeout-s", "40", "--goal-radius-m",
                     str(scenario.goal_radius_m), "--json"])
        armed_in_auto = vehicle.armed and vehicle.mode == PLANE_MODE_AUTO
    finally:
        stub.stop()
        transport.close()
    out, err = capsys.readouterr()
    assert code == 0, err
    outcome = FlightOutcome(**{k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(out).items()})
    assert stub.stats.internal_errors == 0
    assert armed_in_auto
    every_item = tuple(range(1, len(items)))  # takeoff, W1..W6, the loiter at G
    assert outcome.completed and outcome.reached == every_item and outcome.all_reached_in_order
    assert vehicle.reached == list(every_item)
    assert outcome.goal_miss_m <= scenario.goal_radius_m
    assert 0.0 <= outcome.final_true_error_m < 30.0
    assert outcome.max_sigma_m > 0.0 and outcome.flight_time_s > 1400.0
    assert any(t.startswith("Mission complete") for t in outcome.texts)
    check_outcome(outcome, scenario.goal_radius_m)
    # the stub flew exactly the compiled vehicle's flight for its noise key
    model = FlightModel(ModelParams.from_scenario(scenario), flight_plan_from_items(items, scenario))
    rec = fly_record(model, flight_key(3, 0))
    assert outcome.flight_time_s == rec.out_i[O_ARRIVAL_STEP] * model.params.dt_s
    assert abs(outcome.goal_miss_m - rec.out_f[O_GOAL_MISS]) < 1e-3  # float32 on the wire


def test_fly_without_a_vehicle_is_no_heartbeat(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = main(["fly", "--connect", f"udpin:127.0.0.1:{port}", "--heartbeat-timeout-s", "0.5"])
    err = capsys.readouterr().err
    assert code == 10 and "no HEARTBEAT" in err and err.count("\n") == 1
