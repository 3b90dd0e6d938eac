"""ArduPlane SITL, the real autopilot, for the tests and the benchmarks that fly it: harness and flights.

`arduplane_sitl.harness` starts ArduPlane in a private network namespace and
runs a *driver* beside it (the tests' flights and the benchmarks' alike);
`arduplane_sitl.flights` holds the flights both fly: the scenario copies
for the SITL, planning, the drivers with GPS, GPS-denied and for
calibration.

Its own package, next to `sitl_stub` and installed with mavplan
(pyproject.toml), because the tests and the benchmarks both import it: in
``tests/`` a benchmark could reach it only by putting that folder on
``sys.path``.  Not inside `sitl_stub`, whose one job is to *be* the
vehicle (mavplan's simulated one behind a MAVLink endpoint); this package
drives someone else's vehicle.  Like `sitl_stub`, it imports `mavplan`,
never the reverse.  It needs the ArduPlane SITL binary beside the checkout
(CONTRIBUTING.md) and says why not when it is absent (`harness.skip_reason`).
"""
