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
