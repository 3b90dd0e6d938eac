"""A seeded lossy UDP forwarder on 127.0.0.1, for tests and benchmarks of the link.

    peer A  --UDP-->  [listen port]  LossyProxy  --UDP-->  peer B (fixed address)
            <--UDP--                             <--UDP--

Peer A sends to the proxy's listening port (``proxy.port``); the proxy learns
A's address from the first datagram and forwards every datagram to B's fixed
address from a socket of its own, and B's replies back to A.  Each
direction has its own `Impairment`: drop, duplicate, reorder (hold a packet
back so later ones overtake it) and random delay, drawn from the
`numpy.random.Generator` passed in, so a run is reproducible up to thread
timing.  It runs in a thread for at most ``duration_s`` and carries only
loopback traffic.
"""

from __future__ import annotations

import heapq
import math
import select
import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np

MAX_QUEUED = 10_000
MAX_DATAGRAM = 65535


@dataclass(frozen=True)
class Impairment:
    drop: float = 0.0  # probability a datagram is dropped
    duplicate: float = 0.0  # probability a forwarded datagram is sent twice
    reorder: float = 0.0  # probability a datagram is held back by reorder_hold_s
    delay_max_s: float = 0.0  # each datagram is delayed uniformly in [0, delay_max_s]
    reorder_hold_s: float = 0.005

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
        if not (0.0 <= self.delay_max_s <= 1.0 and 0.0 <= self.reorder_hold_s <= 1.0):
            raise ValueError("delay_max_s and reorder_hold_s must be in [0, 1] s")


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    sent: int = 0


@dataclass
class ProxyStats:
    to_b: DirectionStats = field(default_factory=DirectionStats)
    to_a: DirectionStats = field(default_factory=DirectionStats)


class LossyProxy:
    """Forward UDP between a learned peer A and a fixed peer B, impairing both ways."""

    def __init__(self, b_address: tuple[str, int], to_b: Impairment, to_a: Impairment, rng: np.random.Generator,
                 listen_host: str = "127.0.0.1", listen_port: int = 0) -> None:
        self.b_address = b_address
        self.to_b = to_b
        self.to_a = to_a
        self._rng = rng
        self._a_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._b_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._a_sock.bind((listen_host, listen_port))
        self._b_sock.bind((listen_host, 0))
        self._a_sock.setblocking(False)
        self._b_sock.setblocking(False)
        self.port = self._a_sock.getsockname()[1]
        self._a_address: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, int, bytes]] = []  # (due_s, n, direction 0=to_b 1=to_a, data)
        self._n = 0
        self.stats = ProxyStats()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _schedule(self, direction: int, data: bytes, now_s: float) -> None:
        imp, st = (self.to_b, self.stats.to_b) if direction == 0 else (self.to_a, self.stats.to_a)
        st.received += 1
        if self._rng.random() < imp.drop:
            st.dropped += 1
            return
        copies = 1
        if self._rng.random() < imp.duplicate:
            copies = 2
            st.duplicated += 1
        for _ in range(copies):
            if len(self._queue) >= MAX_QUEUED:
                st.dropped += 1
                continue
            due = now_s + self._rng.uniform(0.0, imp.delay_max_s) if imp.delay_max_s > 0 else now_s
            if self._rng.random() < imp.reorder:
                due += imp.reorder_hold_s
                st.reordered += 1
            self._n += 1
            heapq.heappush(self._queue, (due, self._n, direction, data))

    def _flush(self, now_s: float) -> None:
        while self._queue and self._queue[0][0] <= now_s:
            _, _, direction, data = heapq.heappop(self._queue)
            try:
                if direction == 0:
                    self._b_sock.sendto(data, self.b_address)
                    self.stats.to_b.sent += 1
                elif self._a_address is not None:
                    self._a_sock.sendto(data, self._a_address)
                    self.stats.to_a.sent += 1
            except OSError:
                pass  # the peer is gone (ICMP unreachable): as a radio would, lose it

    def _drain(self, sock: socket.socket, direction: int, now_s: float) -> None:
        for _ in range(1000):
            try:
                data, addr = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if direction == 0:
                self._a_address = addr
            self._schedule(direction, data, now_s)

    def run(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        socks = [self._a_sock, self._b_sock]
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= end:
                break
            wait = min(end - now, 0.05)
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - now))
            readable, _, _ = select.select(socks, [], [], wait)
            now = time.monotonic()
            if self._a_sock in readable:
                self._drain(self._a_sock, 0, now)
            if self._b_sock in readable:
                self._drain(self._b_sock, 1, now)
            self._flush(time.monotonic())

    def start(self, duration_s: float = 60.0) -> LossyProxy:
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise ValueError("duration_s must be finite and > 0")
        self._thread = threading.Thread(target=self.run, args=(duration_s,), name="lossy_proxy", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._a_sock.close()
        self._b_sock.close()

    def __enter__(self) -> LossyProxy:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
