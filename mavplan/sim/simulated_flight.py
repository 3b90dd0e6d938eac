"""One simulated flight stepped from Python: the true vehicle, its fixes, its estimator and its autopilot.

`SimulatedFlight` is what the SITL stub flies (`sitl_stub.flying_vehicle`
steps it in simulated time).  It composes four separate parts, each of
which could be swapped for a real one:

* the true vehicle (`mavplan.sim.truth.TrueVehicle`: the Dubins car with
  the model's noise plus the drift the planner does not know);
* the fixes at the true position (`mavplan.sim.fixes.TowerFixes`: every
  tower in range, at most one per ``fix_interval``), applied on board when
  ``tower_fixes`` (the stub's own radios; with ``navigation.fixes:
  gps_input`` as one isotropic position fix a step, as in
  `mavplan.sim.batch_flight`); without them the vehicle takes
  position fixes from outside (`position_fix`: a GPS_INPUT from a fix
  source, as a MAVLink-GPS autopilot does);
* the estimator (`mavplan.sim.estimator.Estimator`: the same compiled EKF
  the Monte Carlo flights run);
* the autopilot (`mavplan.sim.autopilot.Autopilot`: the model's guidance on
  the estimate, switching, arrival, the end of the mission).

One `step` is ``dt_s``: predict, move the truth, the tower fixes, then the
next command.  With the same key and tower fixes on board it flies the
flight `mavplan.sim.batch_flight.fly_record` flies (the tests prove it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.augmented import AugmentedLayout
from ..model.params import FIX_GPS_INPUT
from .autopilot import Autopilot
from .config import FlightModel
from .estimator import X_E, X_N, AugmentedEstimator, Estimator, initial_covariance, position_sigma
from .fixes import TowerFixes, fuse_tower_positions, largest_eigenvalue
from .layout import C_NOISE, PHASE_LANDED
from .truth import TrueVehicle


@dataclass(frozen=True)
class StepEvents:
    """What happened in one step: points switched past, arrival, landing."""

    reached_points: tuple[int, ...] = ()  # indices into FlightPlan.path_e
    arrived: bool = False
    landed: bool = False


class SimulatedFlight:
    """One flight of the simulated vehicle, stepped by the caller (one `step` = dt_s).

    `key` (uint64) picks the noise draws.  ``tower_fixes``: the vehicle measures the towers
    itself (True) or takes its position fixes from outside through `position_fix` (False).
    """

    def __init__(self, model: FlightModel, key: int, tower_fixes: bool = True) -> None:
        self.model = model
        self.key = np.uint64(key)
        p = model.params
        cfg = model.cfg()
        self._cfg = cfg
        self.tower_fixes = bool(tower_fixes)
        self.true_vehicle = TrueVehicle(self.key, cfg, p.n_towers)
        self.fixes = TowerFixes(p.towers, self.key, p.fix_interval_steps, float(cfg[C_NOISE]))
        self.estimator: Estimator
        if p.runs_augmented:  # the augmented EKF (docs/model.md "Airframe error sources", "The autopilot's own gain")
            est = AugmentedEstimator(np.array(p.start, dtype=float), AugmentedLayout.of(p), p.initial_sigma_m,
                                     p.initial_heading_sigma_rad, p.wind_error_sigma_mps, p.airspeed_scale_sigma,
                                     p.heading_bias_sigma_rad)
            est.wind_error_psd = p.wind_error_psd_m2_per_s3
            est.weigh_fixes_by_belief(p.autopilot_velocity_psd_m2_per_s3, p.fix_interval_steps, p.autopilot_hold_var_m2)
            self.estimator = est
        else:
            self.estimator = Estimator(np.array(p.start, dtype=float),
                                       initial_covariance(p.initial_sigma_m, p.initial_heading_sigma_rad))
        self.autopilot = Autopilot(model.plan, cfg, model.icfg())
        self.t = 0
        self.u = 0.0
        self.fixes_last_step = 0
        self.position_fixes = 0
        self.arrival_step = -1
        self.goal_miss_m = math.nan
        self.arrival_true_error_m = math.nan
        self._apply_tower_fixes()
        self._initial = self._command()

    # -- the step --------------------------------------------------------------------------------
    def _apply_tower_fixes(self) -> None:
        used = 0
        if self.tower_fixes:
            towers = self.fixes.towers
            tv = self.true_vehicle
            measured = self.fixes.measure(tv.e_m, tv.n_m, tv.nose_psi_rad, self.t)
            if self.model.params.fix_source == FIX_GPS_INPUT:
                used = self._gps_input_fix(measured, tv.nose_psi_rad)
            else:
                for j, z_range_m, z_bearing_rad in measured:
                    row = towers[j]
                    used += self.estimator.range_bearing(row[0], row[1], row[3], row[4], z_range_m, z_bearing_rad)
        self.fixes_last_step = used

    def _gps_input_fix(self, measured: list[tuple[int, float, float]], nose_psi_rad: float) -> int:
        """The step's measurements as one position fix with R = a^2 I (`mavplan.sim.batch_flight`'s step 1);
        returns the towers fused, 0 when none answered or the fix is withheld (a > max_fix_accuracy_m)."""
        if not measured:
            return 0
        fix_tower = np.array([m[0] for m in measured], dtype=np.int64)
        fix_z = np.array([[m[1], m[2]] for m in measured], dtype=float)
        z_e, z_n, c00, c01, c11 = fuse_tower_positions(self.fixes.towers, fix_tower, fix_z, len(measured),
                                                       nose_psi_rad, float(self._cfg[C_NOISE]))
        a2 = float(largest_eigenvalue(c00, c01, c11))
        if math.sqrt(a2) > self.model.params.max_fix_accuracy_m:
            return 0
        self.estimator.position(z_e, z_n, ((a2, 0.0), (0.0, a2)))
        return len(measured)

    def position_fix(self, east_m: float, north_m: float, cov_m2) -> None:
        """Fuse a position fix from outside (east, north [m], covariance (2, 2) [m^2]) now."""
        self.estimator.position(east_m, north_m, cov_m2)
        self.position_fixes += 1

    def _command(self) -> StepEvents:
        """Guidance at the estimate: the turn rate for the next step, switching and arrival."""
        e, n, psi = (float(v) for v in self.estimator.x[:3])
        ap = self.autopilot
        seg_before = ap.seg
        self.u, arrived = ap.command(e, n, psi)
        pl = self.model.plan
        reached = tuple(range(seg_before + 1, ap.seg + 1)) if not arrived else \
            tuple(range(seg_before + 1, pl.n_points - 1))
        if arrived:
            reached = reached + (pl.n_points - 1,)
            self.arrival_step = self.t
            te, tn, _ = self.true_vehicle.state
            self.goal_miss_m = math.hypot(te - pl.path_e[-1], tn - pl.path_n[-1])
            self.arrival_true_error_m = self.true_error_m
        return StepEvents(reached_points=reached, arrived=arrived, landed=arrived and ap.phase == PHASE_LANDED)

    def initial_events(self) -> StepEvents:
        """Events at launch (step 0): an arrival right at S, if any."""
        return self._initial

    def step(self, hold_u: float | None = None) -> StepEvents:
        """Advance one dt_s: predict, move the truth, apply the tower fixes, then command.

        `hold_u` [rad/s] flies that turn rate instead of the guidance's (MANUAL mode)."""
        if self.phase == PHASE_LANDED:
            return StepEvents()
        u = self.u if hold_u is None else float(hold_u)
        p = self.model.params
        self.estimator.predict(u, p.speed_mps, p.dt_s, p.speed_psd_m2_per_s, p.gyro_psd_rad2_per_s,
                               p.wind_e_mps, p.wind_n_mps, p.wind_psd_m2_per_s)
        self.t += 1
        self.true_vehicle.move(u, self.t)
        self._apply_tower_fixes()
        return self._command()

    # -- what the vehicle reports ------------------------------------------------------------------
    @property
    def phase(self) -> int:
        return self.autopilot.phase

    @property
    def seg(self) -> int:
        return self.autopilot.seg

    @property
    def truth(self) -> np.ndarray:
        return np.array(self.true_vehicle.state, dtype=float)

    @property
    def estimate(self) -> np.ndarray:
        """The EKF's state: [e, n, psi], then b, k, beta with the airframe error sources (all 3 first)."""
        return np.array(self.estimator.x, dtype=float)

    @property
    def covariance(self) -> np.ndarray:
        return np.array(self.estimator.P, dtype=float)

    @property
    def sigma_m(self) -> float:
        return float(position_sigma(self.estimator.P))

    @property
    def true_error_m(self) -> float:
        te, tn, _ = self.true_vehicle.state
        return float(math.hypot(te - self.estimator.x[X_E], tn - self.estimator.x[X_N]))

    @property
    def arrived(self) -> bool:
        return self.arrival_step >= 0

    @property
    def time_s(self) -> float:
        return self.t * self.model.params.dt_s
