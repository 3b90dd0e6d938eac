"""The numerical model of docs/model.md: vehicle, guidance, estimator, batched rollout.

One step, in order
------------------
Row 0 is the start ``(S, psi0)`` with ``P0 = diag(s0^2, s0^2, sh^2)``.  At
every row ``t``:

1. *Fixes* at the row's position: every tower ``j`` with
   ``1 m <= |p - T_j| <= range_m`` whose last fix is at least
   ``fix_interval_steps`` rows old gives a range-bearing EKF update
   (Joseph form), in tower order.  ``fixes[t]`` counts them.
2. ``sigma(t) = sqrt(lambda_max(P[0:2, 0:2]))`` is read.
3. *Guidance* (`guidance.path_turn_rate`, rabbit-carrot or ArduPlane's L1
   by ``params.guidance_law``) at the state at ``t`` and the known wind:
   switch segments, steer the ground track, ``|u| <= u_max``.
   ``segment[t]`` is the active segment after the switch test.
4. *Arrival*: if ``|p - G| <= goal_radius_m`` the rollout ends here, this
   row included (``t_f = t``).  Otherwise it ends without arrival after row
   ``max_steps``.
5. *Step* ``t -> t+1``: ``P <- F P F^T + Q`` with F, Q at the state at t
   (plus ``q_wind dt`` on the position); forward Euler
   ``e += (v cos psi + w_e) dt``, ``n += (v sin psi + w_n) dt``,
   ``psi <- wrap(psi + u dt)`` (psi is kept in (-pi, pi]).

The path is S, [T], W1..WK, G: with a climb-out point T (``params.climb_out``,
``mission.takeoff``) the rollout flies the fixed leg S -> T first
(`guidance.planner_path`).

A path is feasible when it arrives and ``max sigma(0..t_f) <= sigma_bound_m``.
Per-tower fix thinning: a tower that gave a fix at row ``t`` gives the next
one at row ``t + fix_interval_steps`` at the earliest (the default 1 = every
row in range).

Kernel layout
-------------
``params.py``      `ModelParams` (SI units, radians), `ModelParams.from_scenario`;
                   ``params.tower_grid`` is built once per params on first use.
``angles.py``      `wrap_pi_scalar` for compiled code.
``guidance.py``    `path_turn_rate` (scalar, numba): segment switching and the
                   steering law picked by its id (LAW_CARROT, LAW_L1); the
                   simulated vehicle (`mavplan.sim`) calls it on its estimate.
                   `planner_path` (S, [T], W1..WK, G arrays for the rollout).
                   `circle_turn_rate` (loiter), `path_arrays` (S, W1..WK, G
                   polyline), `accept_radii` (acceptance radius per point).
``l1_guidance.py`` ArduPlane's L1 law (`l1_law`, inlined by guidance.py) and
                   its waypoint switching, as kernels.
``estimation.py``  scalar kernels on the 6 unique entries of the symmetric
                   covariance (`predict_sym`, `fix_update_sym` = joint 2-D
                   Joseph update, `position_sigma_sym`) and (3, 3) matrix
                   builders F, Q, H, R, z for real EKFs (filterpy, in the tests).
``towergrid.py``   uniform grid over the towers' coverage discs (CSR lists in
                   tower order): a step tests only the towers of its cell, with
                   the exact range check, so results equal a full scan.
``rollout.py``     one kernel per guidance law (`_make_kernels`): a vehicle
                   per path over ``prange(P)`` (numba threads), state and
                   covariance in scalars, no allocation in the step loop;
                   `rollout_batch` runs it without recording,
                   `rollout_trajectory` on one path, recording every row
                   into preallocated arrays.
``augmented.py``   the augmented EKF (airframe error sources: wind-estimate
                   error, airspeed scale, heading bias, as consider states):
                   `AugmentedLayout`, F, Q, H builders and the generic (n, n)
                   `predict_cov` / `joseph_update` kernels.
``rollout_augmented.py``  the rollout kernel with that covariance; `rollout_batch`
                   and `rollout_trajectory` run it when
                   ``params.runs_augmented``, the 3-state kernel otherwise.
``covariance.py``  `covariance_along_states`: the estimator alone along states
                   a planner computed itself (chainable edge by edge).
``reference.py``   `reference_rollout`: the same model in plain Python, from
                   the text of docs/model.md, sharing no kernel code: the oracle.

All kernels are compiled with ``cache=True`` (first call in a fresh checkout
compiles for a few seconds, later processes load the cache in well under a
second) and ``fastmath=False`` so the compiled and the reference rollout agree
to ~1e-12.  Numba keys each cache entry on the source file of the compiled
function only: after editing ``guidance.py``, ``l1_guidance.py``,
``estimation.py``, ``augmented.py``, ``angles.py`` or ``towergrid.py``, delete ``mavplan/model/__pycache__/*.nbi`` so the
kernels of ``rollout.py`` and ``covariance.py`` that inline them recompile.
"""

from .params import ModelParams
from .rollout import BatchResult, Trajectory, rollout_batch, rollout_trajectory

__all__ = ["ModelParams", "BatchResult", "Trajectory", "rollout_batch", "rollout_trajectory"]
