"""The MAVLink link: put a mission on the vehicle and read it back.

``messages``  the few mission-protocol messages as plain values
``protocol``  the upload / download / clear state machines (no sockets)
``transport`` a small adapter from those values to a pymavlink connection
``client``    heartbeat wait, then upload / download / clear / verify
``compare``   read-back comparison, modulo what ArduPilot changes
``signing``   the MAVLink 2 signing key file
``lossy_proxy`` a seeded lossy UDP forwarder for tests and benchmarks
"""
