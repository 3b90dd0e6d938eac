"""`python -m sitl_stub` as a process, and the stub over TCP.

The process runs with a bounded ``--duration-s`` and must stop by itself.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from mavplan.errors import MissionRejectedError
from mavplan.link.client import LinkOptions, MissionClient
from mavplan.link.protocol import RetryPolicy
from mavplan.link.transport import MavlinkTransport
from mavplan.mission_item import MissionItem
from sitl_stub import StubConfig, StubRunner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OPTIONS = LinkOptions(heartbeat_timeout_s=8.0, retry=RetryPolicy(0.1, 8))


def mission(n: int) -> list[MissionItem]:
    return [MissionItem(seq=0, frame=0, command=16, x=1, y=2, z=3.0)] + [
        MissionItem(seq=i, frame=6, command=16, x=100 * i, y=-100 * i, z=50.0) for i in range(1, n)]


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_stub(*args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "sitl_stub", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_stub_process_signed_with_options(tmp_path):
    key = os.urandom(32)
    key_file = tmp_path / "k.key"
    key_file.write_text(key.hex())
    ground = MavlinkTransport("udpin:127.0.0.1:0", signing_key=key)
    proc = run_stub("--connect", f"udpout:127.0.0.1:{ground.local_port()}", "--sysid", "7", "--compid", "3",
                    "--max-items", "5", "--signing-key", str(key_file), "--duration-s", "3", "--heartbeat-hz", "10")
    try:
        client = MissionClient(ground, OPTIONS)
        assert client.wait_heartbeat() == (7, 3)
        report = client.upload(mission(5))
        assert report.verified
        with pytest.raises(MissionRejectedError, match="MAV_MISSION_NO_SPACE"):
            client.upload(mission(6))
        assert [it.x for it in client.download()[1:]] == [100 * i for i in range(1, 5)]
        t0 = time.monotonic()
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 0
        assert time.monotonic() - t0 < 10
        assert "1 uploads stored, 0 failed, 2 downloads" in err and "(signed)" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        ground.close()


def test_stub_process_bad_key_file_exits_2(tmp_path):
    bad = tmp_path / "bad.key"
    bad.write_text("1234")
    proc = run_stub("--signing-key", str(bad), "--duration-s", "1")
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 2 and "64 hex digits" in err


def test_stub_over_tcp():
    port = free_tcp_port()
    stub = StubRunner(f"tcpin:127.0.0.1:{port}", StubConfig(request_retry_s=0.1), heartbeat_hz=10).start(20.0)
    ground = MavlinkTransport(f"tcp:127.0.0.1:{port}")
    try:
        client = MissionClient(ground, OPTIONS)
        items = mission(50)
        assert client.upload(items).verified
        assert stub.store.items == tuple(items)
    finally:
        ground.close()
        stub.stop()
