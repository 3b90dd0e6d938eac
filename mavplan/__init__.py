"""mavplan: MAVLink missions a fixed-wing UAV can fly without GPS.

Plans the fastest path from S to G whose predicted position uncertainty
(EKF covariance with cellular-tower range/bearing fixes) stays under a
bound, exports it as MAVLink mission items and files, uploads it to an
autopilot and checks it against a simulated vehicle.
"""

__version__ = "0.1.0"
