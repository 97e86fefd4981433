"""Run commands inside a network namespace of the test's own (for udp_multicast).

python-can's ``udp_multicast`` sends multicast; the network rule allows that
only inside a namespace the test made: ``unshare -n``, loopback up, and a
multicast route on loopback, so nothing leaves the namespace.
"""

from __future__ import annotations

import shutil
import subprocess

SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"


def available() -> bool:
    """Whether ``unshare -n`` works here (needs root or user namespaces)."""
    if not (shutil.which("unshare") and shutil.which("ip")):
        return False
    r = subprocess.run(["unshare", "-n", "sh", "-c", SETUP], capture_output=True, timeout=20)
    return r.returncode == 0


def run_in_namespace(script: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run the shell ``script`` in a fresh network namespace with multicast on lo."""
    return subprocess.run(["unshare", "-n", "sh", "-c", f"{SETUP} && {script}"],
                          capture_output=True, text=True, timeout=timeout)


def with_drive(log: str, command: str, drive_args: str = "") -> str:
    """A script: ``learig drive --bus udp_multicast`` (plus ``drive_args``) logging to
    ``log``, then once it has opened its bus (it builds gains and loads compiled code
    first) ``command``, whose exit status it prints as ``rc=N``; the drive runs until the
    command is done, however long a loaded machine takes to start it, and is then
    stopped."""
    import sys

    return (f"{sys.executable} -m learig drive --bus udp_multicast {drive_args} >{log} 2>&1 &"
            f" DRIVE=$!; for i in $(seq 100); do grep -q 'opened bus' {log} 2>/dev/null"
            f" && break; sleep 0.1; done; sleep 0.2; {command}; echo rc=$?; kill $DRIVE; wait")
