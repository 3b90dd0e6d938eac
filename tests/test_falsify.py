"""Property: the certificate is never wrong.  Random small scenarios (testkit/falsify_cases.py: S or G
inside one or several discs, overlapping discs, towers at S or G, P0 above or below the bound,
coverage margins, thinned fixes), a hard search for feasible flights in each (pso, graph, hybrid,
and differential evolution over 1 and 2 waypoints on the same rollout): no feasible flight arrives
before the certified lower bound, none exists where the certificate says none can, and no plan is
printed with a certificate its own flight contradicts.  Budget: ~25 scenarios, well under a minute;
benchmarks/bench_falsify.py runs hundreds."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testkit.falsify_cases import contradictions, scenario_data


class HypothesisDraw:
    """`Draw` from hypothesis' data object (so failures shrink)."""

    def __init__(self, data):
        self.data = data

    def uniform(self, lo, hi):
        return self.data.draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False))

    def integer(self, lo, hi):
        return self.data.draw(st.integers(lo, hi))

    def choice(self, options):
        return self.data.draw(st.sampled_from(options))


@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.data())
def test_no_feasible_flight_contradicts_the_certificate(data):
    scenario = scenario_data(HypothesisDraw(data))
    assert contradictions(scenario, de_iterations=25) == []


@settings(max_examples=15, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.data())
def test_the_certificate_holds_with_airframe_error_sources(data):
    """The same property with the airframe error sources on (docs/model.md "Airframe error sources"): they
    only add to the covariance, so the bound, drawn from the gyro alone, stays a lower bound."""
    draw = HypothesisDraw(data)
    scenario = scenario_data(draw)
    scenario["navigation"]["wind_error_sigma_mps"] = draw.choice((0.3, 1.0, 1.5))
    if draw.choice((False, True)):
        scenario["navigation"].update(airspeed_scale_sigma=0.05, heading_bias_sigma_deg=2.0,
                                      wind_error_noise_mps_per_sqrt_s=0.01)
    assert contradictions(scenario, de_iterations=15) == []


@settings(max_examples=10, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.data())
def test_the_certificate_holds_with_the_autopilots_own_gain(data):
    """And with gps_input fixes weighed by the autopilot's own variance (docs/model.md "The autopilot's own
    gain"), held in a gap or not ("The autopilot's belief in a gap"): the bound drops the covariance at each
    fix, so no gain can undercut it."""
    draw = HypothesisDraw(data)
    scenario = scenario_data(draw)
    scenario["navigation"].update(fixes="gps_input",
                                  autopilot_velocity_noise_mps_per_sqrt_s=draw.choice((0.05, 0.8, 5.0)))
    hold_m = draw.choice((None, 2.0, 20.0))
    if hold_m is not None:
        scenario["navigation"]["autopilot_gap_sigma_m"] = hold_m
    if draw.choice((False, True)):
        scenario["navigation"]["wind_error_sigma_mps"] = 0.3
    assert contradictions(scenario, de_iterations=15) == []
