"""The flight state machine (`mavplan.link.live_flight`) on a fake clock, without sockets."""

from __future__ import annotations

import math

import pytest

from mavplan.common.errors import CommandRefusedError, FlightTimeoutError, TransferTimeoutError
from mavplan.link.live_flight import (
    PHASE_CONFIRM_MODE,
    PHASE_FOLLOW,
    PHASE_START,
    Flight,
    FlightPolicy,
    acceptance_radius_m,
    distance_m,
)
from mavplan.link.messages import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_MISSION_START,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MISSION_STATE_COMPLETE,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    MissionCurrent,
    MissionItemReached,
    NamedValueFloat,
    StatusText,
)
from mavplan.mission.item import MissionItem

POLICY = FlightPolicy(command_timeout_s=1.0, command_retries=3, arm_ready_timeout_s=10.0, arm_retry_interval_s=2.0,
                      mode_confirm_timeout_s=3.0, flight_timeout_s=100.0, telemetry_grace_s=1.0)
AUTO = 10


def hb(armed: bool, mode: int) -> Heartbeat:
    return Heartbeat(1, 3, MAV_MODE_FLAG_SAFETY_ARMED if armed else 0, 4 if armed else 3, mode)


def commands(out) -> list[int]:
    assert all(isinstance(m, CommandLong) for m in out)
    return [m.command for m in out]


def to_follow(f: Flight, t: float = 0.0) -> float:
    """ARM, AUTO (confirmed by the heartbeat), MISSION_START, all accepted at once."""
    assert commands(f.start(t)) == [MAV_CMD_COMPONENT_ARM_DISARM]
    assert commands(f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED), t)) == [MAV_CMD_DO_SET_MODE]
    assert f.on_message(hb(True, 0), t) == []  # a heartbeat before the change: still MANUAL
    assert f.on_message(CommandAck(MAV_CMD_DO_SET_MODE, MAV_RESULT_ACCEPTED), t) == []
    assert f.phase == PHASE_CONFIRM_MODE
    assert commands(f.on_message(hb(True, AUTO), t + 0.5)) == [MAV_CMD_MISSION_START]
    assert f.phase == PHASE_START
    assert f.on_message(CommandAck(MAV_CMD_MISSION_START, MAV_RESULT_ACCEPTED), t + 0.6) == []
    assert f.phase == PHASE_FOLLOW
    return t + 0.6


def test_commands_in_order_then_mission_complete_with_arrival_values():
    f = Flight(POLICY)
    t = to_follow(f)
    f.on_message(MissionCurrent(1, 4, 3), t)
    for seq in (1, 2):
        f.on_message(MissionItemReached(seq), t)
    f.on_message(NamedValueFloat("EST_SIG", 12.5, 1000), t)
    f.on_message(NamedValueFloat("TRUE_ERR", 7.0, 1000), t)
    f.on_message(StatusText(6, "Mission complete (loiter) miss 3.0 m"), t + 1)
    assert f.status.complete and not f.done  # waits for the arrival values
    for name, value in (("GOAL_MISS", 3.0), ("ARR_ERR", 4.0), ("ARR_TIME", 1500.0)):
        f.on_message(NamedValueFloat(name, value, 2000), t + 1.1)
    assert f.done and f.error is None and f.ended_by == "complete"
    s = f.status
    assert s.reached == [1, 2] and s.max_sigma_m == 12.5 and s.goal_miss_m == 3.0 and s.arrival_time_s == 1500.0


def test_lost_ack_is_resent_with_confirmation_counting_then_times_out():
    f = Flight(POLICY)
    first = f.start(0.0)
    assert first[0].confirmation == 0 and first[0].params[0] == 1.0
    assert f.on_timer(0.5) == []  # not yet
    again = f.on_timer(1.0)
    assert commands(again) == [MAV_CMD_COMPONENT_ARM_DISARM] and again[0].confirmation == 1
    assert len(f.on_timer(2.0)) == 1
    assert f.on_timer(3.0) == [] and f.done
    assert isinstance(f.error, TransferTimeoutError) and f.error.exit_code == 11
    assert "no COMMAND_ACK for MAV_CMD_COMPONENT_ARM_DISARM after 3 tries of 1 s" in str(f.error)


def test_refused_command_is_its_own_error_naming_command_and_result():
    f = Flight(POLICY)
    f.start(0.0)
    f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED), 0.0)
    f.on_message(CommandAck(MAV_CMD_DO_SET_MODE, MAV_RESULT_DENIED), 0.1)
    assert f.done and isinstance(f.error, CommandRefusedError) and f.error.exit_code == 15
    assert str(f.error) == "the vehicle answered MAV_CMD_DO_SET_MODE with MAV_RESULT_DENIED"


def test_ack_of_another_command_is_ignored_and_in_progress_waits():
    f = Flight(POLICY)
    f.start(0.0)
    assert f.on_message(CommandAck(MAV_CMD_MISSION_START, MAV_RESULT_DENIED), 0.1) == [] and not f.done
    assert f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_IN_PROGRESS), 0.9) == []
    assert f.deadline_s == pytest.approx(1.9)  # the vehicle is on it: the wait starts again
    assert commands(f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED), 1.5)) == [
        MAV_CMD_DO_SET_MODE]


def test_arm_is_retried_while_the_vehicle_is_not_ready_then_goes_on():
    f = Flight(POLICY)
    f.start(0.0)
    not_ready = CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_TEMPORARILY_REJECTED)
    assert f.on_message(not_ready, 0.1) == [] and not f.done
    assert f.on_message(not_ready, 0.2) == []  # the same refusal twice (a duplicate): one retry only
    assert f.on_timer(1.0) == []  # waits the retry interval, no resend
    assert commands(f.on_timer(2.1)) == [MAV_CMD_COMPONENT_ARM_DISARM]
    f.on_message(not_ready, 2.2)
    assert commands(f.on_timer(4.2)) == [MAV_CMD_COMPONENT_ARM_DISARM]
    assert commands(f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED), 4.3)) == [
        MAV_CMD_DO_SET_MODE]
    assert f.status.arm_attempts == 3


def test_arm_not_ready_for_too_long_is_a_refusal():
    f = Flight(POLICY)
    f.start(0.0)
    t = 0.0
    for _ in range(20):
        if f.done:
            break
        f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_TEMPORARILY_REJECTED), t)
        t = f.deadline_s if math.isfinite(f.deadline_s) else t
        f.on_timer(t)
    assert f.done and isinstance(f.error, CommandRefusedError)
    assert "TEMPORARILY_REJECTED for 10 s" in str(f.error) and "not ready to arm" in str(f.error)
    assert t <= POLICY.arm_ready_timeout_s + POLICY.command_timeout_s


def test_mode_not_confirmed_by_heartbeat_is_a_refusal():
    f = Flight(POLICY)
    f.start(0.0)
    f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED), 0.0)
    f.on_message(CommandAck(MAV_CMD_DO_SET_MODE, MAV_RESULT_ACCEPTED), 0.1)
    f.on_message(hb(True, 0), 1.0)
    assert f.on_timer(3.0) == [] and not f.done
    f.on_timer(3.1)
    assert isinstance(f.error, CommandRefusedError) and "HEARTBEAT still says mode 0 after 3 s" in str(f.error)


def test_flight_that_does_not_end_is_a_flight_timeout():
    f = Flight(POLICY)
    t = to_follow(f)
    f.on_message(MissionCurrent(2, 5, 3), t + 50)
    assert f.on_timer(t + 99) == [] and not f.done
    f.on_timer(t + 100)
    assert isinstance(f.error, FlightTimeoutError) and f.error.exit_code == 16
    assert "did not end within 100 s (at item 2 of 5)" in str(f.error)


def test_reaching_the_last_item_ends_the_flight_without_mission_complete():
    """ArduPlane at a final NAV_LOITER_UNLIM: MISSION_ITEM_REACHED of the last seq, never COMPLETE."""
    f = Flight(POLICY)
    t = to_follow(f)
    f.on_message(MissionCurrent(3, 4, 3), t)
    f.on_message(MissionItemReached(2), t)
    assert not f.status.reached_last
    f.on_message(MissionItemReached(3), t + 1)
    assert f.status.reached_last and not f.done  # the grace for the arrival values
    f.on_timer(t + 2)
    assert f.done and f.error is None and f.ended_by == "reached last item" and not f.status.complete


def test_being_inside_the_last_items_radius_ends_the_flight():
    last = MissionItem(seq=3, frame=6, command=17, param3=-80.0, x=-353000000, y=1491000000, z=100.0)
    f = Flight(POLICY, last_item=last)
    t = to_follow(f)
    f.on_message(MissionCurrent(3, 4, 3), t)
    far = 0.003e7  # 0.003 deg of latitude: ~334 m
    f.on_message(GlobalPositionInt(1000, last.x + int(far), last.y), t)
    assert not f.status.reached_last
    f.on_message(GlobalPositionInt(2000, last.x + int(0.001e7), last.y), t + 1)  # ~111 m < 80 + 90
    assert f.status.reached_last and f.ended_by == "reached last item"


def test_mission_state_complete_and_disarm_end_the_flight():
    f = Flight(POLICY)
    t = to_follow(f)
    f.on_message(MissionCurrent(1, 5, 3), t)  # under way
    f.on_message(MissionCurrent(4, 5, MISSION_STATE_COMPLETE), t)
    assert f.status.complete and f.ended_by == "complete"
    g = Flight(POLICY)
    t = to_follow(g)
    g.on_message(hb(True, AUTO), t)
    g.on_message(hb(False, AUTO), t + 1)
    assert g.ended_by == "disarmed" and not g.status.complete


def test_geometry_helpers():
    assert distance_m(0, 0, 10_000_000, 0) == pytest.approx(111_195, rel=1e-4)  # one degree of latitude
    wp = MissionItem(seq=1, frame=6, command=16, param2=30.0)
    assert acceptance_radius_m(wp, 90.0) == 30.0
    assert acceptance_radius_m(MissionItem(seq=1, frame=6, command=16), 90.0) == 90.0
    assert acceptance_radius_m(MissionItem(seq=1, frame=6, command=17, param3=-60.0), 90.0) == 150.0


@pytest.mark.parametrize("field, value", [("command_timeout_s", 0.0), ("flight_timeout_s", math.inf),
                                          ("arm_ready_timeout_s", -1.0), ("command_retries", 0)])
def test_policy_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        FlightPolicy(**{field: value})


def test_arduplane_counts_total_without_home_and_reports_the_do_item():
    """ArduPlane 4.7, mission home, takeoff, speed item, W1, loiter (seq 0..4): MISSION_CURRENT total 4
    (home left out), MISSION_ITEM_REACHED 2 (the DO_ item) and 3 (W1), nothing for the loiter.  Reaching
    W1 (seq total - 1) is not the end; being at the loiter inside the arrival radius, on its circle, is."""
    from mavplan.link.fly import reached_in_order

    last = MissionItem(seq=4, frame=3, command=17, param3=120.0, x=130000000, y=777000000, z=120.0)
    f = Flight(FlightPolicy(arrival_radius_m=150.0, **{k: getattr(POLICY, k) for k in (
        "command_timeout_s", "arm_ready_timeout_s", "flight_timeout_s")}), last_item=last)
    t = to_follow(f)
    f.on_message(MissionCurrent(3, 4, 0), t)
    f.on_message(MissionItemReached(2), t)
    f.on_message(MissionItemReached(3), t + 1)
    f.on_message(MissionCurrent(4, 4, 0), t + 1)
    f.on_message(GlobalPositionInt(1000, last.x + int(0.0015e7), last.y), t + 2)  # ~167 m: outside 150 m
    assert not f.status.reached_last and not f.done
    f.on_message(GlobalPositionInt(2000, last.x + int(0.0012e7), last.y), t + 3)  # ~133 m: inside, not on it yet
    assert not f.status.reached_last and not f.done
    f.on_message(GlobalPositionInt(2400, last.x + int(0.00118e7), last.y), t + 3)  # ~131 m: on the circle
    assert f.status.reached_last and f.ended_by == "reached last item"
    assert reached_in_order([2, 3], 4, expected=(3, 4), arrived_at_last=True)
    assert not reached_in_order([2, 3], 4, expected=(3, 4), arrived_at_last=False)  # the loiter never came
    assert not reached_in_order([3, 2], 4, expected=(2, 3))  # out of order
    assert not reached_in_order([2], 4, expected=(3, 4), arrived_at_last=True)  # W1 skipped
    assert reached_in_order([1, 2, 3, 4], 5)  # without expected: every item 1..total-1, as before


def test_message_intervals_are_asked_for_before_arming_and_tracks_recorded_from_auto():
    from mavplan.link.messages import MAV_CMD_SET_MESSAGE_INTERVAL, SimState

    f = Flight(FlightPolicy(message_intervals=((164, 200_000.0),)))
    out = f.start(0.0)
    assert commands(out) == [MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_COMPONENT_ARM_DISARM]
    assert out[0].params[:2] == (164.0, 200_000.0)
    f.on_message(GlobalPositionInt(500, 1, 2), 0.0)
    f.on_message(SimState(3, 4), 0.0)
    f.on_message(hb(True, AUTO), 0.05)  # armed in AUTO before this flight's commands: not its launch
    f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED), 0.1)
    assert f.status.est_track == [] and f.status.true_track == []  # not launched yet
    # AUTO accepted (armed): the launch, at the vehicle's time then, not at its next heartbeat
    f.on_message(CommandAck(MAV_CMD_DO_SET_MODE, MAV_RESULT_ACCEPTED), 0.1)
    assert f.status.auto_time_s == 0.5
    f.on_message(GlobalPositionInt(1500, 5, 6), 0.2)
    f.on_message(SimState(7, 8), 0.2)
    assert f.status.est_track == [(1.5, 5, 6)] and f.status.true_track == [(1.5, 7, 8)]


def test_a_simulators_flight_time_dates_the_launch():
    """FLT_TIME (s since launch, the SITL stub) puts the launch where the simulator had it."""
    f = Flight(POLICY)
    t = to_follow(f)
    f.on_message(GlobalPositionInt(100_000, 1, 2), t)
    f.on_message(NamedValueFloat("FLT_TIME", 37.0, 130_000), t)
    assert f.status.auto_time_s == pytest.approx(93.0)
    f.on_message(NamedValueFloat("FLT_TIME", 60.0, 155_000), t)  # once: later values do not move it
    assert f.status.auto_time_s == pytest.approx(93.0)


def test_what_the_vehicle_said_before_this_flight_does_not_end_it():
    """A mission flown before: its COMPLETE, its "Mission complete" and its items reached are old news."""
    f = Flight(POLICY)
    f.start(0.0)
    f.on_message(MissionCurrent(4, 5, MISSION_STATE_COMPLETE), 0.0)
    f.on_message(StatusText(6, "Mission complete (loiter)"), 0.0)
    f.on_message(MissionItemReached(4), 0.0)
    t = to_follow(f, 0.1)
    assert not f.status.complete and f.status.reached == [] and not f.done
    f.on_message(MissionCurrent(4, 5, MISSION_STATE_COMPLETE), t)  # a stale one, after the start
    assert not f.status.complete
    f.on_message(MissionCurrent(1, 5, 3), t + 1)  # the new flight under way
    f.on_message(MissionItemReached(1), t + 2)
    f.on_message(MissionCurrent(4, 5, MISSION_STATE_COMPLETE), t + 3)
    assert f.status.complete and f.status.reached == [1] and f.ended_by == "complete"


def test_a_launch_heard_before_the_vehicle_clock_takes_the_first_time_stamp():
    """A vehicle ready to arm at once says armed in AUTO before its position stream (asked for at the start)
    carries a time: the launch is then the first time-stamped message, not time 0 (a flight time since boot)."""
    f = Flight(POLICY)
    to_follow(f)  # armed and AUTO heartbeats, and no GLOBAL_POSITION_INT yet
    assert math.isnan(f.status.auto_time_s)
    f.on_message(GlobalPositionInt(812_345, 0, 0), 1.0)
    assert f.status.auto_time_s == 812.345
    f.on_message(GlobalPositionInt(813_345, 0, 0), 2.0)
    assert f.status.auto_time_s == 812.345 and f.status.est_track[-1][0] == 813.345
    g = Flight(POLICY)
    g.on_message(GlobalPositionInt(500_000, 0, 0), 0.0)  # the clock known before the launch: the launch takes it
    to_follow(g)
    assert g.status.auto_time_s == 500.0


def test_between_auto_and_mission_start_the_last_flights_end_is_still_old_news():
    """A vehicle still at the end of the mission it flew before, away from the last item (circling it wider
    than the arrival radius): AUTO accepted, MISSION_START not yet answered; what it says then is of its
    last flight, and a flight that ends only after MISSION_START was accepted."""
    last = MissionItem(seq=4, frame=3, command=16, x=10_000_000, y=20_000_000, z=100.0)
    f = Flight(POLICY, last_item=last)
    assert commands(f.start(0.0)) == [MAV_CMD_COMPONENT_ARM_DISARM]
    f.on_message(CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED), 0.0)
    f.on_message(hb(True, AUTO), 0.0)  # already in AUTO: MISSION_START follows the mode's ACK
    assert commands(f.on_message(CommandAck(MAV_CMD_DO_SET_MODE, MAV_RESULT_ACCEPTED), 0.1)) == [MAV_CMD_MISSION_START]
    f.on_message(GlobalPositionInt(100_000, 10_010_000, 20_000_000), 0.2)  # 111 m from the last item
    f.on_message(MissionCurrent(4, 5, MISSION_STATE_COMPLETE), 0.3)
    f.on_message(StatusText(6, "Mission complete (loiter)"), 0.3)
    assert not f.status.complete and not f.done
    f.on_message(CommandAck(MAV_CMD_MISSION_START, MAV_RESULT_ACCEPTED), 0.4)
    assert f.phase == PHASE_FOLLOW and not f.done
    f.on_message(GlobalPositionInt(101_000, 0, 0), 0.5)  # at the start of the new flight
    f.on_message(MissionCurrent(4, 5, MISSION_STATE_COMPLETE), 0.6)
    assert f.status.complete and f.ended_by == "complete"


def test_a_final_loiter_circling_outside_the_arrival_ball_ends_the_flight_on_its_circle():
    """The goal ball 150 m, the loiter at G 150 m: ArduPlane circles on the ball's edge (a little outside it),
    never inside, and never reports the loiter reached: on its circle, the flight is over."""
    loiter = MissionItem(seq=4, frame=3, command=17, param3=150.0, x=0, y=0, z=100.0)
    policy = FlightPolicy(command_timeout_s=1.0, flight_timeout_s=100.0, telemetry_grace_s=1.0, arrival_radius_m=150.0)
    f = Flight(policy, last_item=loiter)
    t = to_follow(f)
    f.on_message(GlobalPositionInt(100_000, 90_000, 0), t)  # 1 km out: under way
    f.on_message(MissionCurrent(4, 5, 3), t + 1)
    f.on_message(GlobalPositionInt(110_000, 15_000, 0), t + 2)  # 167 m: joining the circle, not on it yet
    f.on_message(MissionCurrent(4, 5, 3), t + 2)
    assert not f.status.reached_last
    f.on_message(GlobalPositionInt(120_000, 14_300, 0), t + 3)  # 159 m: on the circle
    f.on_message(MissionCurrent(4, 5, 3), t + 3)
    assert f.status.reached_last and f.ended_by == "reached last item"


def _at_loiter(radius_m: float, goal_m: float = 150.0):
    loiter = MissionItem(seq=4, frame=3, command=17, param3=radius_m, x=0, y=0, z=100.0)
    policy = FlightPolicy(command_timeout_s=1.0, flight_timeout_s=100.0, telemetry_grace_s=1.0,
                          arrival_radius_m=goal_m)
    f = Flight(policy, last_item=loiter)
    t = to_follow(f)
    f.on_message(GlobalPositionInt(100_000, 90_000, 0), t)  # 1 km out: under way
    f.on_message(MissionCurrent(4, 5, 3), t)
    return f, t


def test_the_goal_ball_edge_is_not_arrival_at_a_loiter_inside_it():
    """Loiter 120 m inside a 150 m goal: crossing the ball's edge is not the end (the truth is then outside
    half of the time); the circle is, at 1.1 x its radius."""
    f, t = _at_loiter(120.0)
    for i, lat_e7 in enumerate((13_400, 12_800, 12_200)):  # 149, 142, 136 m: inside the ball, closing in
        f.on_message(GlobalPositionInt(110_000 + 200 * i, lat_e7, 0), t + 1 + 0.2 * i)
        assert not f.status.reached_last, lat_e7
    f.on_message(GlobalPositionInt(110_800, 11_800, 0), t + 2)  # 131 m: on the circle
    assert f.status.reached_last and f.status.end_time_s == pytest.approx(110.8)


def test_a_loiter_flown_wider_than_asked_ends_once_the_distance_stops_falling():
    """ArduPlane scales a loiter's radius by EAS2TAS squared: asked 120 m, it may circle at 140 m, never within
    132 m.  Inside the goal ball, the distance to the centre falling by less than 1 m in 3 s is arrival."""
    f, t = _at_loiter(120.0)
    boot_ms, dist = 110_000, [148.0, 144.0, 141.0, 140.2, 140.0, 140.1, 139.9, 140.0, 140.0, 140.1, 140.0]
    ended_at = None
    for i, d_m in enumerate(dist):
        f.on_message(GlobalPositionInt(boot_ms + 500 * i, round(d_m / 111_195 * 1e7), 0),
                     t + 1 + 0.5 * i)
        if f.status.reached_last and ended_at is None:
            ended_at = i
    # 144 m at 0.5 s .. 140.0 m at 3.5 s: 4 m, closing; 141 m at 1 s .. 140.0 m at 4 s: 1 m, still closing;
    # 140.2 m at 1.5 s .. 140.1 m at 4.5 s: settled
    assert ended_at == 9, ended_at
    assert f.status.end_time_s == pytest.approx(114.5)


def test_a_loiter_left_to_the_autopilots_radius_ends_when_settled():
    f, t = _at_loiter(0.0)
    for i in range(12):  # on an 80 m circle (WP_LOITER_RAD) from 2 s on
        d_m = max(80.0, 148.0 - 40.0 * i)
        f.on_message(GlobalPositionInt(110_000 + 500 * i, round(d_m / 111_195 * 1e7), 0), t + 1 + 0.5 * i)
    assert f.status.reached_last
