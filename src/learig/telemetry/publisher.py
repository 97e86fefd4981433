"""The rig side of telemetry: decimated, never-blocking publication.

:class:`TelemetryPublisher` owns one Zenoh session for one process (plant,
drive or sequence runner). It declares a publisher per stream with
congestion control DROP (a slow or dead monitor loses samples, the caller
never waits), a liveliness token ``learig/<rig>/alive/<process>``, and, when
asked, the queryables ``learig/<rig>/config`` and ``learig/<rig>/health``.

Telemetry is read-only: the publisher declares no subscriber, so nothing a
monitor puts under ``learig/<rig>/**`` reaches the rig.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import zenoh

from learig.errors import TelemetryError
from learig.telemetry import keys
from learig.telemetry.codec import SampleEncoder, encoding
from learig.telemetry.config import DEFAULT_PORT, Role, load_config
from learig.telemetry.session import open_session


class _StreamState:
    """Per-stream decimation state and its Zenoh publisher."""

    __slots__ = ("decimated", "latest", "latest_t", "next_due", "period", "publisher",
                 "sent", "tolerance")

    def __init__(self, publisher: zenoh.Publisher, rate_hz: float | None) -> None:
        self.publisher = publisher
        self.period = 0.0 if not rate_hz else 1.0 / rate_hz
        # Samples a hair early (float jitter of k * dt) still count as due.
        self.tolerance = self.period * 1e-3
        self.next_due = float("-inf")
        self.latest: Mapping[str, Any] | None = None
        self.latest_t = 0.0
        self.sent = 0
        self.decimated = 0


class TelemetryPublisher:
    """Publishes one process's telemetry streams on Zenoh.

    Parameters
    ----------
    rig_id : str
        Rig id, the second key segment (``learig/<rig-id>/...``).
    process : str
        Name of the liveliness token, one of :data:`~learig.telemetry.keys.PROCESSES`
        by convention (``plant``, ``drive``, ``sequence``).
    zenoh_config : str, Path or zenoh.Config, optional
        A JSON5 file or a ready configuration; default: ``ZENOH_CONFIG`` or the
        loopback default of ``role``.
    role : {"hub", "member"}, optional
        Topology role for the default configuration: ``hub`` (listens on
        127.0.0.1:``port``) for the plant, ``member`` (client of the hub) otherwise.
    port : int
        Hub port of the default configuration.
    rates : mapping of str to float or None, optional
        Per-stream publish rate in Hz of the caller's time ``t``, overriding
        :attr:`Stream.rate_hz <learig.telemetry.keys.Stream>`; None sends every sample.
    config : mapping, optional
        Rig configuration served as JSON at ``learig/<rig>/config``; no
        queryable when None.
    serve_health : bool, optional
        Serve the latest ``rig/health`` sample at ``learig/<rig>/health``
        (default: when ``process`` is ``plant``).
    priority : zenoh.Priority
        Zenoh priority of the samples (below real-time and interactive traffic).
    session : zenoh.Session, optional
        Use this open session instead of opening one (it is not closed by
        :meth:`close`).
    """

    def __init__(self, rig_id: str = keys.DEFAULT_RIG, process: str = "plant", *,
                 zenoh_config: str | Path | zenoh.Config | None = None,
                 role: Role | None = None, port: int = DEFAULT_PORT,
                 rates: Mapping[str, float | None] | None = None,
                 config: Mapping[str, Any] | None = None, serve_health: bool | None = None,
                 priority: zenoh.Priority = zenoh.Priority.DATA_LOW,
                 session: zenoh.Session | None = None) -> None:
        self.rig_id = keys.check_rig_id(rig_id)
        self.process = process
        rates = dict(rates or {})
        for name in rates:
            keys.stream(name)  # unknown names fail here, not silently
        if role is None:
            role = "hub" if process == "plant" else "member"
        if session is None:
            cfg = (zenoh_config if isinstance(zenoh_config, zenoh.Config)
                   else load_config(zenoh_config, role, port))
            session = open_session(cfg, f"the {process} publisher ({role})")
            self._owns_session = True
        else:
            self._owns_session = False
        self.session = session
        self._encoder = SampleEncoder()
        self._lock = threading.Lock()  # the queryable threads read config
        self._errors = 0
        self._streams: dict[str, _StreamState] = {}
        for name, spec in keys.STREAMS.items():
            pub = session.declare_publisher(
                keys.stream_key(self.rig_id, name), encoding=encoding(spec.schema),
                congestion_control=zenoh.CongestionControl.DROP, priority=priority)
            self._streams[name] = _StreamState(pub, rates.get(name, spec.rate_hz))
        self._token = session.liveliness().declare_token(keys.alive_key(self.rig_id, process))
        self._config: Mapping[str, Any] | None = None
        self._queryables: list[zenoh.Queryable] = []
        if config is not None:
            self.set_config(config)
            self._queryables.append(session.declare_queryable(
                keys.config_key(self.rig_id), self._reply_config, complete=True))
        if serve_health if serve_health is not None else process == "plant":
            self._queryables.append(session.declare_queryable(
                keys.health_key(self.rig_id), self._reply_health, complete=True))
        self._closed = False

    def publish(self, stream: str, sample: Mapping[str, Any], t: float) -> bool:
        """Offer one sample; send it if the stream's decimation says it is due.

        Parameters
        ----------
        stream : str
            Stream name, e.g. ``plant/state`` (see :data:`~learig.telemetry.keys.STREAMS`).
        sample : mapping of str to number or str
            Flat sample; the key ``t`` is reserved. Not copied: do not change it
            while this call runs (a later change is fine).
        t : float
            Source time of the sample, seconds (plant time: simulated under the
            virtual clock). Decimation counts in this time base; a time that
            jumps back (a new run) restarts it.

        Returns
        -------
        bool
            True if the sample went out, False if decimated (or the session is
            gone: telemetry errors never reach the caller, see :attr:`stats`).

        Raises
        ------
        TelemetryError
            For an unknown stream or a value that is not a number or a string.
        """
        try:
            st = self._streams[stream]
        except KeyError:
            keys.stream(stream)  # raises, listing the known streams
            raise
        st.latest = sample
        st.latest_t = t
        if t + st.tolerance < st.next_due:
            if t >= st.next_due - st.period:
                st.decimated += 1
                return False
            st.next_due = t  # time went back: a new run
        payload = self._encoder.encode(sample, t)
        due = st.next_due + st.period
        st.next_due = due if due > t else t + st.period
        try:
            st.publisher.put(payload)
        except zenoh.ZError:
            self._errors += 1  # closed session: count, never disturb the caller
            return False
        st.sent += 1
        return True

    def due(self, stream: str, t: float) -> bool:
        """True if a sample of ``stream`` at time ``t`` would be sent now.

        Lets a caller skip building a sample that decimation would drop (e.g.
        a dict from a ring row); :meth:`publish` still decides.
        """
        st = self._streams[keys.stream(stream).name]
        return not (st.next_due - st.period <= t < st.next_due - st.tolerance)

    def event(self, text: str, t: float, level: str = "info") -> bool:
        """Publish a sequence event (``sequence/events``, never decimated by default)."""
        return self.publish("sequence/events", {"text": text, "level": level}, t)

    def set_config(self, config: Mapping[str, Any]) -> None:
        """Replace the configuration served at ``learig/<rig>/config``.

        Raises
        ------
        TelemetryError
            If ``config`` cannot be written as JSON.
        """
        try:
            text = json.dumps(config, default=str)
        except (TypeError, ValueError) as err:
            raise TelemetryError(f"rig config is not JSON-serialisable: {err}") from err
        with self._lock:
            self._config = json.loads(text)

    @property
    def stats(self) -> dict[str, Any]:
        """Counters: per stream ``sent`` and ``decimated``, and put ``errors``."""
        out: dict[str, Any] = {name: {"sent": st.sent, "decimated": st.decimated}
                               for name, st in self._streams.items()}
        out["errors"] = self._errors
        return out

    def has_subscribers(self, stream: str) -> bool:
        """True if some subscriber (a monitor) currently matches ``stream``'s key."""
        return bool(self._streams[keys.stream(stream).name].publisher.matching_status.matching)

    def latest(self, stream: str) -> dict[str, Any] | None:
        """A copy of the last sample offered on ``stream`` (sent or not), with ``t``."""
        st = self._streams[keys.stream(stream).name]
        if st.latest is None:
            return None
        return {keys.TIME_FIELD: st.latest_t, **st.latest}

    def _reply_config(self, query: zenoh.Query) -> None:
        with self._lock:
            body = json.dumps(self._config)
        query.reply(query.key_expr, body, encoding=encoding(keys.CONFIG_SCHEMA))

    def _reply_health(self, query: zenoh.Query) -> None:
        health = self.latest("rig/health") or {}
        body = self._encoder.encode({k: v for k, v in health.items() if k != keys.TIME_FIELD},
                                    health.get(keys.TIME_FIELD, 0.0))
        query.reply(query.key_expr, body, encoding=encoding(keys.HEALTH_SCHEMA))

    def close(self) -> None:
        """Withdraw the liveliness token and queryables; close the session if owned."""
        if self._closed:
            return
        self._closed = True
        for q in self._queryables:
            q.undeclare()
        self._token.undeclare()
        for st in self._streams.values():
            st.publisher.undeclare()
        if self._owns_session:
            self.session.close()

    def __enter__(self) -> TelemetryPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
