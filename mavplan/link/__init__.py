"""The MAVLink link: put a mission on the vehicle, read it back, fly it.

``messages``  the few mission-protocol and flight messages as plain values
``protocol``  the upload / download / clear state machines (no sockets)
``flight``    the arm / AUTO / start / follow state machine (no sockets)
``transport`` the one place a MAVLink connection is opened (`MavlinkEndpoint`,
              also under the SITL stub) and the adapter from those values to it
``client``    heartbeat wait, then upload / download / clear / verify / fly
``compare``   read-back comparison, modulo what ArduPilot changes
``signing``   the MAVLink 2 signing key file
``lossy_proxy`` a seeded lossy UDP forwarder for tests and benchmarks
"""
