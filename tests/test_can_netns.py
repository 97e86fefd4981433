"""Two processes on udp_multicast inside a network namespace this test creates.

``unshare -n`` gives the child shell a fresh network namespace with only a
loopback interface; the test brings it up and routes multicast to it, so no
frame can leave. In it run ``learig drive`` (the emulated drive as a process),
a plant-side script sending strut state and rig control at 1 kHz and reading
the force back, and ``learig can dump`` decoding the live traffic.
"""

from __future__ import annotations

import collections
import json
import shutil
import subprocess
import sys
import textwrap

import pytest

PLANT = textwrap.dedent('''
    import json, sys, time
    import can
    from learig.drivers.bus import open_bus
    from learig.drivers.emulated import RigMode
    from learig.drivers.rigside import (RigSide, corner_map, rig_control_values,
                                        strut_state_values, strut_truth_values)
    SETPOINT = 1500.0
    rig = RigSide()
    bus = open_bus("udp_multicast")
    z = corner_map(0.0)
    t0 = time.monotonic()
    k = force_frames = at_setpoint = 0
    peak = 0.0
    statuses = {}
    status_frame = None
    drive_state = 0
    enable = True
    def done():
        # The force at the setpoint for 200 frames, and the drive's own status saying it
        # is active with no strut timeout: a VM stall may have latched it safe for a
        # while (the re-enable above brings it back), so wait for that, not for a time.
        return (at_setpoint >= 200 and status_frame is not None
                and status_frame["DriveStatusState"] == 2
                and status_frame["FaultStrutTimeout"] == 0)

    while time.monotonic() - t0 < float(sys.argv[1]) and not done():
        frames = [rig.frame("StrutState", strut_state_values(k, z, z)),
                  rig.frame("StrutTruth", strut_truth_values(k, z, z, z))]
        if k % 10 == 0:
            # An operator's re-enable: a VM stall may time a stream out and latch the
            # drive safe; it leaves that only on a 0 -> 1 edge of RigEnable.
            enable = not (drive_state == 4 and enable)
            frames.append(rig.frame("RigControl", rig_control_values(
                RigMode.FORCE_TEST, enable, setpoints=corner_map(SETPOINT), heartbeat=k)))
        for fid, data in frames:
            bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False,
                                 is_fd=True, bitrate_switch=True))
        while (msg := bus.recv(0.0)) is not None:
            st = rig.receive(msg.arbitration_id, msg.data, time.monotonic() - t0)
            if st is None:
                continue
            statuses[st.name] = statuses.get(st.name, 0) + 1
            if st.usable and msg.arbitration_id == rig.rx_force.frame_id:
                force_frames += 1
                f = rig.force
                drive_state = int(f["DriveState"])
                peak = max(peak, abs(f["ForceActual_FL"]))
                if f["DriveState"] == 2 and abs(f["ForceActual_FL"] - SETPOINT) <= 0.5:
                    at_setpoint += 1
            elif st.usable:
                status_frame = rig.status
        k += 1
        slack = t0 + k * 1e-3 - time.monotonic()
        if slack > 0:
            time.sleep(slack)
    bus.shutdown()
    print(json.dumps({"steps": k, "force_frames": force_frames, "at_setpoint": at_setpoint,
                      "peak": peak, "statuses": statuses, "status": status_frame}))
''')

NETNS = r'''
set -e
ip link set lo up
ip route add 224.0.0.0/4 dev lo
"$PY" -m learig can dump --bus udp_multicast --json --duration 300 \
    --message StrutState --message ForceDemand > "$D/dump.jsonl" 2> "$D/dump.err" &
DUMP=$!
"$PY" -m learig drive --bus udp_multicast --duration 300 --strut-timeout 0.2 \
    --rig-timeout 0.5 2> "$D/drive.log" &
DRIVE=$!
# both have joined the group before the plant starts sending (two members of
# 239.74.163.2 on lo, as the kernel counts them), and the drive is running (it logs
# the bus it opened); up to 60 s each on a loaded machine
for i in $(seq 600); do
    awk '$1 == "02A34AEF" && $2 >= 2 {ok = 1} END {exit !ok}' /proc/net/igmp && break
    sleep 0.1
done
for i in $(seq 600); do
    grep -q 'opened bus' "$D/drive.log" && break
    sleep 0.1
done
"$PY" "$D/plant.py" 60 > "$D/plant.json"
# the plant has stopped: wait for the drive to time its strut stream out (the last of
# its activations, re-enables and strut timeouts is a strut timeout), up to 60 s
for i in $(seq 600); do
    grep -E 'drive active|cleared by re-enable|drive fault STRUT_TIMEOUT' "$D/drive.log" \
        | tail -n 1 | grep -q STRUT_TIMEOUT && break
    sleep 0.1
done
kill -TERM $DRIVE
wait $DRIVE || true
kill -TERM $DUMP
wait $DUMP || true
'''


def _unshare_works() -> bool:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    r = subprocess.run(["unshare", "-n", "sh", "-c",
                        "ip link set lo up && ip route add 224.0.0.0/4 dev lo"],
                       capture_output=True, timeout=30)
    return r.returncode == 0


pytestmark = pytest.mark.skipif(not _unshare_works(),
                                reason="needs unshare -n and ip (root) for a private netns")


def test_drive_and_plant_processes_exchange_frames_over_udp_multicast(tmp_path):
    (tmp_path / "plant.py").write_text(PLANT)
    env = {"PY": sys.executable, "D": str(tmp_path), "PATH": "/usr/sbin:/usr/bin:/sbin:/bin"}
    r = subprocess.run(["unshare", "-n", "sh", "-c", NETNS], env=env, capture_output=True,
                       text=True, timeout=400)
    drive_log = (tmp_path / "drive.log").read_text()
    assert r.returncode == 0, f"{r.stderr}\n{drive_log}"
    plant = json.loads((tmp_path / "plant.json").read_text())
    # the drive went active on the plant's stream and its force reached the setpoint
    # Frames crossed and the drive answered the setpoint; how often on time depends on
    # this shared VM's stalls, which is timing, not behaviour.
    assert plant["peak"] == pytest.approx(1500.0, abs=0.5), (plant, drive_log)
    assert plant["at_setpoint"] >= 200, (plant, drive_log)
    # Every frame from the drive passed the plant's E2E check of CRC and data id (no
    # ERROR), and the counters ran on (OK). The counter's other statuses are losses of the
    # receiver's own: UDP drops datagrams when a loaded machine leaves a socket unread
    # for longer than its buffer lasts (~50 ms here), and each status then follows from
    # how many went (INITIAL after a timeout, OK_SOME_LOST, WRONG_SEQUENCE, even
    # REPEATED when 15 went). The counters themselves are checked frame by frame
    # without a socket in between (test_can_e2e, test_faults_injector).
    assert plant["statuses"].get("OK", 0) > 200
    assert "ERROR" not in plant["statuses"], plant["statuses"]
    # the plant ran until the drive's status said active (a stall may trip it for a while)
    assert plant["status"]["DriveStatusState"] == 2, (plant, drive_log)
    assert plant["status"]["FaultStrutTimeout"] == 0
    # the drive process saw the plant's stream through its own E2E receivers
    assert "drive active" in drive_log
    # when the plant stopped, the drive timed its stream out and went to its safe state
    assert "drive fault STRUT_TIMEOUT" in drive_log
    assert "state SAFE" in drive_log.splitlines()[-1]
    # and the live dump decoded both directions with the DBC
    rows = [json.loads(line) for line in (tmp_path / "dump.jsonl").read_text().splitlines()]
    names = {row["name"] for row in rows}
    assert names == {"StrutState", "ForceDemand"}, names
    force = [row for row in rows if row["name"] == "ForceDemand"]
    statuses = collections.Counter((row["name"], row["e2e"]) for row in rows)
    # (the dump is a receiver as above: a loaded machine may make it lose datagrams)
    assert statuses["StrutState", "OK"] > 0 and statuses["ForceDemand", "OK"] > 0, statuses
    assert not [k for k in statuses if k[1] == "ERROR"], statuses
    assert "ForceActual_FL" in force[-1]["signals"]
