"""Zenoh configuration: loopback-only defaults, explicit files for a lab network.

Three roles share one topology. The **hub** (the plant-side telemetry process)
is a peer that listens on ``tcp/127.0.0.1:7447``. **Monitors** (``learig
monitor``, ``learig view``) are peers that connect there and listen nowhere.
Other rig processes that publish (the drive, the sequence runner) are
**members**: Zenoh clients of the hub, because with gossip scouting off two
peers never relay for each other, while a peer routes for its clients.
Multicast and gossip scouting are off in every role, so nothing is sent to
any address but the configured endpoints.

A lab setup (router endpoints, TLS) is a JSON5 file given by ``--zenoh-config
FILE`` or the ``ZENOH_CONFIG`` environment variable; it is used as written.
See ``learig/data/zenoh-lab.json5`` for a documented example.
"""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path
from typing import Any, Literal

import zenoh

from learig.errors import ConfigError

#: Loopback address of every default endpoint.
LOOPBACK = "127.0.0.1"

#: Port the hub listens on by default.
DEFAULT_PORT = 7447

#: Environment variable naming a Zenoh JSON5 configuration file.
ENV_VAR = "ZENOH_CONFIG"

#: How long a member (drive, sequence runner) waits at start for the hub, ms.
MEMBER_WAIT_MS = 5000

#: Session roles (see the module docstring).
Role = Literal["hub", "monitor", "member"]
ROLES: tuple[str, ...] = ("hub", "monitor", "member")


def default_config_dict(role: Role = "monitor", port: int = DEFAULT_PORT) -> dict[str, Any]:
    """The default configuration of ``role`` as a plain dict (JSON5-compatible).

    Parameters
    ----------
    role : {"hub", "monitor", "member"}
        Which side of the topology.
    port : int
        TCP port of the hub on 127.0.0.1.

    Returns
    -------
    dict
        Zenoh configuration: scouting off, endpoints on 127.0.0.1 only.
    """
    if role not in ROLES:
        raise ConfigError("zenoh default config", "role", f"{role!r} is not one of {ROLES}")
    endpoint = f"tcp/{LOOPBACK}:{int(port)}"
    hub = role == "hub"
    connect: dict[str, Any] = {"endpoints": [] if hub else [endpoint]}
    if not hub:
        # Reconnect soon after a plant restart (the default backoff grows to 4 s).
        connect["retry"] = {"period_init_ms": 200, "period_max_ms": 1000}
    if role == "member":
        connect["timeout_ms"] = MEMBER_WAIT_MS  # a client waits this long for the hub
    return {
        "mode": "client" if role == "member" else "peer",
        "listen": {"endpoints": [endpoint] if hub else []},
        "connect": connect,
        "scouting": {
            # No scouting delay: nothing to discover, only the explicit endpoint.
            "delay": 0,
            "multicast": {"enabled": False},
            "gossip": {"enabled": False},
        },
        # The admin space would expose the session's config to anyone connected.
        "adminspace": {"enabled": False},
    }


def default_config(role: Role = "monitor", port: int = DEFAULT_PORT) -> zenoh.Config:
    """The default :class:`zenoh.Config` of ``role`` (see :func:`default_config_dict`)."""
    return zenoh.Config.from_json5(json.dumps(default_config_dict(role, port)))


def load_config(path: str | Path | None = None, role: Role = "monitor",
                port: int = DEFAULT_PORT) -> zenoh.Config:
    """The Zenoh configuration to use: a file if one is named, else the default.

    Parameters
    ----------
    path : str or Path, optional
        JSON5 configuration file (``--zenoh-config``). Without it, the file
        named by ``ZENOH_CONFIG``; without that, :func:`default_config`.
    role : {"hub", "monitor", "member"}
        Role for the default configuration.
    port : int
        Hub port for the default configuration.

    Returns
    -------
    zenoh.Config

    Raises
    ------
    ConfigError
        If the file cannot be read or is not a valid Zenoh configuration; the
        message names the file and Zenoh's reason.
    """
    if path is None:
        path = os.environ.get(ENV_VAR) or None
    if path is None:
        return default_config(role, port)
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(path, "", f"cannot read Zenoh config: {err.strerror or err}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(path, "", f"not UTF-8 text (byte {err.start})") from err
    try:
        return zenoh.Config.from_json5(text)
    except zenoh.ZError as err:
        raise ConfigError(path, "", f"not a valid Zenoh config: {err}") from err


def endpoints(config: zenoh.Config) -> dict[str, list[str]]:
    """The ``listen`` and ``connect`` endpoints of ``config``, for display and checks."""
    out: dict[str, list[str]] = {}
    for side in ("listen", "connect"):
        eps = json.loads(config.get_json(f"{side}/endpoints"))
        if isinstance(eps, dict):  # per-mode form {router: [...], peer: [...]}
            eps = [e for v in eps.values() for e in v]
        out[side] = list(eps or [])
    return out


def describe(config: zenoh.Config) -> str:
    """One line: mode, listen and connect endpoints."""
    mode = json.loads(config.get_json("mode"))
    eps = endpoints(config)
    return (f"zenoh {mode}; listen {', '.join(eps['listen']) or 'none'}; "
            f"connect {', '.join(eps['connect']) or 'none'}")


def free_port(host: str = LOOPBACK) -> int:
    """A TCP port free on ``host`` now (bound, then released): for tests and benchmarks."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
