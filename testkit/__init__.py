"""What the tests and the benchmarks both run: ArduPlane SITL's flights and the certificate's falsification cases.

* `testkit.arduplane`: ArduPlane SITL, the real autopilot, in a private
  network namespace, and a *driver* run beside it;
* `testkit.arduplane_flights`: the flights the ArduPlane tests and the
  ArduPlane benchmarks fly (the scenario copies for the SITL, planning, the
  drivers with GPS, GPS-denied and for calibration);
* `testkit.falsify_cases`: random small scenarios that stress the quality
  certificate and a hard search for flights in each (tests/test_falsify.py
  under hypothesis, benchmarks/bench_falsify.py seeded).

A package of its own beside `mavplan` and `sitl_stub`, declared in
pyproject.toml and installed with them, because tests/ and benchmarks/ both
import it: inside tests/ a benchmark could reach it only by putting that
folder on ``sys.path``.  Not in `mavplan`: none of it is the product (no
command, no library function runs it).  Not in `sitl_stub`, whose one job is
to *be* a vehicle (mavplan's simulated one behind a MAVLink endpoint); this
drives ArduPilot's.  It imports `mavplan`, never the reverse.  The ArduPlane
parts need the SITL binary beside the checkout (CONTRIBUTING.md) and say why
not when it is absent (`testkit.arduplane.skip_reason`).
"""
