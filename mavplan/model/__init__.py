"""The numerical model of MODEL.md: vehicle, guidance, estimator, batched rollout.

One step, in order
------------------
Row 0 is the start ``(S, psi0)`` with ``P0 = diag(s0^2, s0^2, sh^2)``.  At
every row ``t``:

1. *Fixes* at the row's position: every tower ``j`` with
   ``1 m <= |p - T_j| <= range_m`` whose last fix is at least
   ``fix_interval_steps`` rows old gives a range-bearing EKF update
   (Joseph form), in tower order.  ``fixes[t]`` counts them.
2. ``sigma(t) = sqrt(lambda_max(P[0:2, 0:2]))`` is read.
3. *Guidance* (rabbit-carrot) at the state at ``t``: switch segments, place
   the carrot, ``u = clip(gain * wrap(psi_d - psi), +-u_max)``.
   ``segment[t]`` is the active segment after the switch test.
4. *Arrival*: if ``|p - G| <= goal_radius_m`` the rollout ends here, this
   row included (``t_f = t``).  Otherwise it ends without arrival after row
   ``max_steps``.
5. *Step* ``t -> t+1``: ``P <- F P F^T + Q`` with F, Q at the state at t;
   forward Euler ``e += v dt cos psi``, ``n += v dt sin psi``,
   ``psi <- wrap(psi + u dt)`` (psi is kept in (-pi, pi]).

A path is feasible when it arrives and ``max sigma(0..t_f) <= sigma_bound_m``.
Per-tower fix thinning: a tower that gave a fix at row ``t`` gives the next
one at row ``t + fix_interval_steps`` at the earliest (the default 1 = every
row in range).

Kernel layout
-------------
``params.py``      `ModelParams` (SI units, radians), `ModelParams.from_scenario`.
``angles.py``      `wrap_pi_scalar` for compiled code.
``guidance.py``    `carrot_turn_rate` (scalar, numba) and `path_arrays`.
``estimation.py``  scalar kernels on the 6 unique entries of the symmetric
                   covariance (`predict_sym`, `fix_update_sym` as two scalar
                   Joseph updates, `position_sigma_sym`) and (3, 3) matrix
                   builders F, Q, H, R, z for real EKFs.
``rollout.py``     `_simulate_path`: one vehicle, all state in registers, no
                   allocation in the step loop; `rollout_batch` runs it over
                   ``prange(P)`` (numba threads, ``cache=True``), and
                   `rollout_trajectory` runs the same kernel once, recording
                   every row into preallocated arrays.
``reference.py``   `reference_rollout`: the same model in plain Python, from
                   the text of MODEL.md, as the test oracle.
``coverage.py``    (planned) covariance along a given state sequence, for planners
"""

from .params import ModelParams
from .rollout import BatchResult, Trajectory, rollout_batch, rollout_trajectory

__all__ = ["ModelParams", "BatchResult", "Trajectory", "rollout_batch", "rollout_trajectory"]
