"""Opening Zenoh sessions that are always closed.

A Zenoh session left open when the interpreter finalizes can hang the exit
(its threads wait for the GIL), so every session opened here is closed by an
``atexit`` hook if its owner did not close it first.
"""

from __future__ import annotations

import atexit

import zenoh

from learig.errors import TelemetryError

# Sessions opened here (Session takes no weak references); closed ones are pruned.
_open: list[zenoh.Session] = []


def open_session(config: zenoh.Config, what: str = "telemetry") -> zenoh.Session:
    """Open a Zenoh session that is closed at interpreter exit at the latest.

    Parameters
    ----------
    config : zenoh.Config
        Its configuration (see :mod:`learig.telemetry.config`).
    what : str
        What the session is for, for the error message.

    Raises
    ------
    TelemetryError
        If Zenoh cannot open it (for example a client with no hub to connect to,
        or a listen port already taken).
    """
    try:
        session = zenoh.open(config)
    except zenoh.ZError as err:
        raise TelemetryError(f"cannot open the Zenoh session for {what}: {err}") from err
    _open[:] = [s for s in _open if not s.is_closed()]
    _open.append(session)
    return session


@atexit.register
def _close_all() -> None:
    for session in _open:
        if not session.is_closed():
            session.close()
