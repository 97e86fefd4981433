"""The publishing side over real Zenoh sessions on 127.0.0.1 (no mocks).

Each test takes its own free port, so nothing here touches 7447 or another
test's sessions.
"""

from __future__ import annotations

import ipaddress
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from learig.benchmarks.telemetry import cycle_costs, plant_sample
from learig.telemetry import TelemetryPublisher
from learig.telemetry.config import default_config, free_port
from learig.telemetry.monitor import Monitor
from learig.telemetry.session import open_session

from .polling import wait

RIG = "t1"


@pytest.fixture
def port():
    return free_port()


@pytest.fixture
def pub(port):
    p = TelemetryPublisher(RIG, "plant", port=port, config={"vehicle": "xj", "rate_hz": 1000})
    yield p
    p.close()


def test_three_monitors_receive_one_publisher(pub, port):
    mons = [Monitor(RIG, port=port) for _ in range(3)]
    try:
        assert wait(lambda: pub.has_subscribers("plant/state"), 60)
        sample = plant_sample()
        # Until every monitor's subscription is through (a fixed sleep was too short on a
        # loaded machine): samples 10 ms apart from t = 10 s, each one past the 100 Hz
        # decimation, and all after the run below starts (at t = 0: a new run).
        warm = iter(range(10**6))
        last = [0.0]

        def all_hear() -> bool:
            last[0] = 10.0 + next(warm) * 1e-2
            assert pub.publish("plant/state", sample, last[0])
            return all(m.state.counts.get("plant/state", 0) for m in mons)

        assert wait(all_hear, 60)
        # The last warm-up sample has landed in every monitor, so all before it have
        # (one publisher, in order): what arrives from here is the run's.
        assert wait(lambda: all(m.state.latest["plant/state"]["t"] == last[0] for m in mons),
                    60)
        before = [m.state.counts["plant/state"] for m in mons]
        for k in range(1000):  # 1 s of plant time at 1 kHz (t = 0: decimation starts anew)
            if pub.publish("plant/state", sample, k * 1e-3):
                # paced as the loop publishes, not in one burst: the publisher drops what
                # its queue cannot take (congestion control DROP), by design
                time.sleep(0.01)
        assert wait(lambda: all(m.state.counts["plant/state"] - b >= 100
                                for m, b in zip(mons, before, strict=True)), 60)
        for m, b in zip(mons, before, strict=True):
            # decimated to 100 Hz, none lost
            assert m.state.counts["plant/state"] - b == 100
            assert m.state.latest["plant/state"]["x2_FL"] == sample["x2_FL"]
            assert m.state.alive == {"plant": True}
    finally:
        for m in mons:
            m.close()


def test_decimation_is_per_stream_configurable_and_restarts_on_time_going_back(port):
    with TelemetryPublisher(RIG, "plant", port=port,
                            rates={"plant/state": 50.0, "rig/health": None}) as p:
        sent = [p.publish("plant/state", {"a": 1.0}, k * 1e-3) for k in range(1000)]
        assert sum(sent) == 50 and sent[0] and sent[20] and not sent[10]
        assert all(p.publish("rig/health", {"cycles": k}, k * 1e-3) for k in range(10))
        assert p.publish("plant/state", {"a": 1.0}, 0.0)  # a new run starts at t = 0
        assert p.stats["plant/state"] == {"sent": 51, "decimated": 950}


def test_encoding_declares_json_with_schema(pub, port):
    got = []
    s = open_session(default_config("monitor", port))
    try:
        s.declare_subscriber(f"learig/{RIG}/**", lambda x: got.append(str(x.encoding)))
        assert wait(lambda: pub.has_subscribers("drive/status"), 60)
        pub.publish("drive/status", {"force_FL": 1.0}, 0.0)
        assert wait(lambda: got, 60)
        assert got == ["application/json;learig.drive_status.v1"]
    finally:
        s.close()


def test_queryables_return_config_and_current_health(pub, port):
    with Monitor(RIG, port=port) as mon:
        assert wait(lambda: mon.query("config", timeout=0.5) is not None, 60)
        assert mon.query("config", timeout=30) == {"vehicle": "xj", "rate_hz": 1000}
        for k in range(25):
            pub.publish("rig/health", {"cycles": k, "overruns": 0}, k * 1e-3)
        # Current health: the last sample offered, even if decimated out of the stream.
        assert mon.query("health", timeout=30) == {"t": 0.024, "cycles": 24, "overruns": 0}


def test_telemetry_is_read_only(pub, port):
    """Nothing on the rig side subscribes: a monitor's puts reach no one and change nothing."""
    s = open_session(default_config("monitor", port))
    try:
        probes = [s.declare_publisher(k) for k in (
            f"learig/{RIG}/config", f"learig/{RIG}/health", f"learig/{RIG}/plant/state",
            f"learig/{RIG}/command", f"learig/{RIG}/**")]

        def matching() -> list[bool]:
            return [p.matching_status.matching for p in probes]

        # Instead of a fixed wait for the declarations: a subscriber on the rig's side (a
        # control the test declares on the hub's session) shows in every probe's matching
        # status once the routes are in place, and goes when undeclared.
        control = pub.session.declare_subscriber(f"learig/{RIG}/**", lambda x: None)
        assert wait(lambda: all(matching()), 60)
        control.undeclare()
        assert wait(lambda: not any(matching()), 60)
        assert matching() == [False] * len(probes)  # the rig's own: none
        # The control again, to show when the puts below have reached the hub.
        seen = []
        control = pub.session.declare_subscriber(
            f"learig/{RIG}/**", lambda x: seen.append(x.payload.to_string()))
        assert wait(lambda: all(matching()), 60)
        for p in probes:
            p.put(json.dumps({"vehicle": "evil", "cycles": -1}))
        s.put(f"learig/{RIG}/config", "{}")
        s.put(f"learig/{RIG}/marker", "done")  # after the others, in order
        assert wait(lambda: "done" in seen, 60)
        assert len(seen) == len(probes) + 2  # every put reached the hub
        control.undeclare()
        replies = [r.ok.payload.to_string() for r in s.get(f"learig/{RIG}/config", timeout=30)]
        assert [json.loads(r) for r in replies] == [{"vehicle": "xj", "rate_hz": 1000}]
        assert pub.latest("plant/state") is None  # nothing was injected
    finally:
        s.close()


def _patient_hub(port):
    """The hub's default config, but a blocking queue would wait an hour for a stalled
    peer before closing its link (Zenoh's default is 5 s): a publish that blocked would
    hang here, not just take 5 s."""
    cfg = default_config("hub", port)
    cfg.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                     str(3600 * 10**6))
    return cfg


def test_a_stalled_subscriber_does_not_block_publish(port):
    """A subscriber whose callback never returns: its queue fills, DROP drops, and every
    publish returns (what each costs meanwhile: ``telemetry_stalled_publish_us``, bench)."""
    pub = TelemetryPublisher(RIG, "plant", zenoh_config=_patient_hub(port))
    s = open_session(default_config("monitor", port))
    received = []
    release = threading.Event()

    def slow(sample):
        received.append(1)
        release.wait(600)  # stalls the subscriber's receive path until the test ends

    try:
        s.declare_subscriber(f"learig/{RIG}/**", slow)
        assert wait(lambda: pub.has_subscribers("sequence/events"), 60)
        big = {f"f{i}": float(i) for i in range(200)}  # ~4 kB payloads fill buffers fast
        done = []

        def flood():
            for _ in range(30000):  # ~120 MB: far more than the socket buffers and queues
                pub.publish("sequence/events", big, 0.0)  # never decimated
            done.append(True)

        threading.Thread(target=flood, daemon=True).start()
        # A publish that blocked would wait for the stalled subscriber: for the hour.
        assert wait(lambda: done, 120), "publish blocked behind a stalled subscriber"
        assert len(received) == 1 and not release.is_set()  # stuck in its first callback
        assert pub.has_subscribers("sequence/events")  # and still connected
        assert pub.stats["sequence/events"]["sent"] == 30000 and pub.stats["errors"] == 0
    finally:
        release.set()
        s.close()
        pub.close()


_STALLED_MONITOR = """
import sys, time
from learig.telemetry.config import default_config
from learig.telemetry.session import open_session
s = open_session(default_config("monitor", int(sys.argv[1])))
s.declare_subscriber("learig/**", lambda x: None)
print("ready", flush=True)
time.sleep(600)
"""


def test_killed_and_stopped_monitors_do_not_hold_up_the_publisher(port):
    """A SIGSTOPped monitor whose buffers are full, then the same one killed: every
    cycle's publishes return, decimation goes on, nothing fails, and the hub lets the
    dead monitor go. (The cost per cycle with each, against the 5 us target:
    ``telemetry_cycle_cost_stopped_us`` and ``telemetry_cycle_cost_killed_us``, bench.)"""
    pub = TelemetryPublisher(RIG, "plant", zenoh_config=_patient_hub(port))
    child = subprocess.Popen([sys.executable, "-c", _STALLED_MONITOR, str(port)],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        assert wait(lambda: pub.has_subscribers("plant/state"), 60)
        os.kill(child.pid, signal.SIGSTOP)  # a hung monitor: its socket stops reading
        big = {f"f{i}": float(i) for i in range(200)}
        done = []

        def stopped_phase():
            for _ in range(20000):  # ~80 MB: socket buffers and Zenoh queues are full after this
                pub.publish("sequence/events", big, 0.0)
            cycle_costs(pub, 3000, t0=10.0)  # 3 s of plant cycles
            done.append(True)

        threading.Thread(target=stopped_phase, daemon=True).start()
        # A publish that blocked would wait for the stopped monitor: for the hour.
        assert wait(lambda: done, 120), "publish blocked behind a stopped monitor"
        sent = {k: pub.stats[k]["sent"] for k in ("plant/state", "drive/status", "rig/health")}
        assert sent == {"plant/state": 300, "drive/status": 300, "rig/health": 30}
        os.kill(child.pid, signal.SIGKILL)
        child.wait(30)
        assert wait(lambda: not pub.has_subscribers("plant/state"), 60)  # the peer is gone
        cycle_costs(pub, 3000, t0=20.0)
        assert pub.stats["plant/state"] == {"sent": 600, "decimated": 5400}
        assert pub.stats["sequence/events"]["sent"] == 20000 and pub.stats["errors"] == 0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        pub.close()


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def _inet_sockets(pid: int, inodes: set[str]) -> list[tuple[str, str, str]]:
    """(proto, local, remote) of the IPv4/IPv6 sockets among ``inodes`` of the process."""
    out = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        lines = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
        for line in lines:
            f = line.split()
            if f[9] in inodes:
                out.append((proto, _addr(f[1]), _addr(f[2])))
    return out


def _addr(hexaddr: str) -> str:
    """``ip:port`` of a /proc/net address; IPv4-mapped IPv6 shown as IPv4."""
    host, port = hexaddr.split(":")
    raw = bytes.fromhex(host)
    if len(raw) == 4:
        ip = ipaddress.IPv4Address(raw[::-1])
    else:  # four 32-bit words, each in host (little-endian) order
        ip6 = ipaddress.IPv6Address(b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
        ip = ip6.ipv4_mapped or ip6
    return f"{ip}:{int(port, 16)}"


def test_no_socket_binds_or_connects_anywhere_but_loopback(port):
    """Hub, monitor and member sessions, live, hold only 127.0.0.1 sockets."""
    before = _socket_inodes(os.getpid())
    with TelemetryPublisher(RIG, "plant", port=port) as hub, \
            Monitor(RIG, port=port) as mon, \
            TelemetryPublisher(RIG, "drive", port=port) as drive:
        assert wait(lambda: hub.has_subscribers("plant/state"), 60)
        hub.publish("plant/state", {"x2_FL": 0.01}, 0.0)
        drive.publish("drive/status", {"force_FL": 10.0}, 0.0)
        assert wait(lambda: "drive/status" in mon.state.latest and "plant/state" in
                    mon.state.latest, 60)
        # a member routes via the hub
        assert wait(lambda: mon.state.alive.get("drive") is True, 60)
        socks = _inet_sockets(os.getpid(), _socket_inodes(os.getpid()) - before)
    tcp = [s for s in socks if s[0].startswith("tcp")]
    assert len(tcp) >= 5  # the hub's listener, two connections with both ends here
    assert [s[1] for s in tcp if s[2].endswith(":0")] == [f"127.0.0.1:{port}"]  # one listener
    for proto, local, remote in socks:
        assert local.startswith("127.0.0.1:"), (proto, local, remote)
        assert remote.startswith(("127.0.0.1:", "0.0.0.0:0")), (proto, local, remote)
    assert not [s for s in socks if s[0].startswith("udp")]  # no scouting sockets


def test_a_member_waits_for_a_late_hub(port):
    """The drive may start before the plant: its client session waits for the hub."""
    hub = []
    opening = threading.Event()

    def open_hub():
        opening.set()
        hub.append(TelemetryPublisher(RIG, "plant", port=port))

    timer = threading.Timer(0.5, open_hub)
    timer.start()
    try:
        with TelemetryPublisher(RIG, "drive", port=port) as drive:
            # It returned once connected: after the hub began to open (the hub's own
            # constructor may still be declaring its streams in the timer's thread).
            assert opening.is_set()
            assert wait(lambda: hub, 60)
            assert drive.publish("drive/status", {"force_FL": 1.0}, 0.0)
    finally:
        timer.join()
        for h in hub:
            h.close()


def test_due_predicts_publish(port):
    with TelemetryPublisher(RIG, "plant", port=port) as p:
        for k in range(100):
            t = k * 1e-3
            assert p.due("plant/state", t) == p.publish("plant/state", {"a": 1.0}, t)


def test_publish_after_close_of_the_session_never_raises(port):
    s = zenoh.open(default_config("hub", port))
    p = TelemetryPublisher(RIG, "plant", session=s)
    s.close()
    assert p.publish("plant/state", {"a": 1.0}, 0.0) is False
    assert p.stats["errors"] == 1
    p.close()
