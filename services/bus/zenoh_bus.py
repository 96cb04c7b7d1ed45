"""The Zenoh adapter of the live mill: the only module that imports zenoh.

Telemetry leaves through a bounded queue drained by one sender thread, so the real-time loop
never waits on the network: a full queue drops the sample and counts it. Setpoints arrive through
a subscriber, the state snapshot is served by a queryable, and a liveliness token says the mill
is up.

Examples
--------
>>> from services.bus import keys
>>> with ZenohBus.open(listen=["tcp/127.0.0.1:0"]) as bus:  # doctest: +SKIP
...     bus.publish(keys.looper_telemetry(1), {"t": 0.0, "theta_deg": 20.0, "seq": 0})
True
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import queue
import threading
from collections.abc import Callable, Iterator, Sequence
from os import PathLike
from typing import Any, NamedTuple

import zenoh

from millsim.errors import MillsimError, shown
from services.bus import codec, keys

_log = logging.getLogger(__name__)

DEFAULT_LISTEN = ("tcp/127.0.0.1:7447",)
MODES = ("peer", "client", "router")

SetpointCallback = Callable[["int | None", "dict[str, float] | None", "str | None"], None]
StateCallback = Callable[[], dict[str, Any]]


class BusError(MillsimError):
    """The Zenoh session could not be opened or a key was refused."""


class _Outgoing(NamedTuple):
    key: str
    payload: bytes


@functools.cache
def _init_zenoh_log() -> None:
    # Zenoh's Rust logger is process-global; set it once, quiet unless RUST_LOG asks otherwise.
    zenoh.init_log_from_env_or("error")


def _endpoint_list(endpoints: Sequence[str], field: str) -> str:
    if isinstance(endpoints, str):
        raise ValueError(f"{field} must be a list of endpoints, got the string {endpoints!r}")
    return json.dumps([str(e) for e in endpoints])


def build_config(
    mode: str = "peer",
    listen: Sequence[str] | None = None,
    connect: Sequence[str] = (),
    config_file: str | PathLike[str] | None = None,
    gossip: bool = False,
) -> zenoh.Config:
    """Build a Zenoh config with explicit endpoints and multicast scouting off.

    Parameters
    ----------
    mode : {"peer", "client", "router"}
    listen : list of str, optional
        Endpoints to listen on. Default: ``DEFAULT_LISTEN`` for peers and routers, none for
        clients, and the file's own value when `config_file` is given.
    connect : list of str
        Endpoints to connect to (a router, for client mode). Empty keeps the file's value.
    config_file : path, optional
        A Zenoh JSON5 config used as the base; the arguments above override it.
    gossip : bool
        Gossip scouting. Off by default so a session only meets the endpoints it was given.

    Notes
    -----
    Multicast scouting is always off: on a plant network a stray session must not join the mill.
    """
    if mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {MODES}")
    if mode == "client" and not connect and config_file is None:
        raise ValueError("mode 'client' needs connect endpoints (the router to talk to)")
    conf = zenoh.Config.from_file(str(config_file)) if config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if listen is None and config_file is None:
        listen = DEFAULT_LISTEN if mode != "client" else ()
    if listen is not None:
        conf.insert_json5("listen/endpoints", _endpoint_list(listen, "listen"))
    if connect or config_file is None:
        conf.insert_json5("connect/endpoints", _endpoint_list(connect, "connect"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", json.dumps(bool(gossip)))
    return conf


def _zerror_text(exc: zenoh.ZError) -> str:
    # ZError messages end in " at /path/to/file.rs:LINE." of the Rust source: not for users.
    return str(exc).split(" at /")[0].strip()


def _check_publish_key(key: str) -> None:
    """Refuse keys Zenoh cannot publish on, here rather than in the sender thread."""
    if "*" in key or "$" in key:
        raise BusError(f"key {key!r} has a wildcard; publish on concrete keys only")
    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError as exc:
        raise BusError(f"key {key!r} is not a Zenoh key expression: {_zerror_text(exc)}") from None


class ZenohBus:
    """One Zenoh session of one mill: telemetry out, setpoints in, state on request.

    Build it with :meth:`open`; the constructor takes an already open session.
    """

    def __init__(self, session: zenoh.Session, mill: str, queue_size: int = 20000, batch_size: int = 512) -> None:
        if queue_size < 1:
            raise ValueError(f"queue_size {queue_size} must be >= 1")
        self._session = session
        self._mill = keys.check_mill(mill)
        self._queue: queue.Queue[_Outgoing] = queue.Queue(maxsize=queue_size)
        self._batch_size = batch_size
        self._publishers: dict[str, zenoh.Publisher] = {}  # touched by the sender thread only
        self._checked_keys: set[str] = set()
        self._failed_keys: set[str] = set()
        self._subscribers: list[zenoh.Subscriber] = []
        self._queryable: zenoh.Queryable | None = None
        self._counts_lock = threading.Lock()
        self._published = 0
        self._dropped = 0
        self._failed = 0
        self._stopping = threading.Event()
        self._closed = False
        self._token = session.liveliness().declare_token(keys.alive(self._mill))
        self._sender = threading.Thread(target=self._sender_loop, name=f"zenoh-bus-{mill}", daemon=True)
        self._sender.start()

    @classmethod
    def open(
        cls,
        mill: str = keys.DEFAULT_MILL,
        listen: Sequence[str] | None = None,
        connect: Sequence[str] = (),
        mode: str = "peer",
        config_file: str | PathLike[str] | None = None,
        *,
        queue_size: int = 20000,
        gossip: bool = False,
    ) -> ZenohBus:
        """Open a session with :func:`build_config` and declare the liveliness token.

        Raises
        ------
        BusError
            If Zenoh refuses the config or cannot open the session (e.g. the port is taken).
        """
        keys.check_mill(mill)
        _init_zenoh_log()
        try:
            conf = build_config(mode, listen, connect, config_file, gossip)
            session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise BusError(
                f"cannot open zenoh session (mode={mode}, listen={listen}, connect={list(connect)}): "
                f"{_zerror_text(exc)}"
            ) from None
        return cls(session, mill, queue_size=queue_size)

    @property
    def mill(self) -> str:
        """The mill name used in every key."""
        return self._mill

    # -- telemetry out -------------------------------------------------------------------------

    def publish(self, key: str, payload: dict[str, Any]) -> bool:
        """Queue one sample for `key`; never blocks.

        The payload is encoded here, so the caller may reuse its dict and sees a ``ValueError``
        for NaN at once. Returns False, and counts a drop, if the queue is full or the bus closed.
        """
        if key not in self._checked_keys:
            _check_publish_key(key)
            self._checked_keys.add(key)
        data = codec.encode(payload)
        if self._stopping.is_set():
            self._count_drop()
            return False
        try:
            self._queue.put_nowait(_Outgoing(key, data))
        except queue.Full:
            self._count_drop()
            return False
        return True

    def publish_event(self, t: float, kind: str, detail: str, **fields: Any) -> bool:
        """Queue one event on the events key; `kind` must be one of ``keys.EVENT_KINDS``."""
        if kind not in keys.EVENT_KINDS:
            raise ValueError(f"event kind {kind!r} is not one of {keys.EVENT_KINDS}")
        return self.publish(keys.events(self._mill), {"t": t, "kind": kind, "detail": detail, **fields})

    def stats(self) -> dict[str, int]:
        """Counters: samples published, dropped (queue full or closed), failed puts, queue depth."""
        with self._counts_lock:
            return {
                "published": self._published,
                "dropped": self._dropped,
                "failed": self._failed,
                "queue_depth": self._queue.qsize(),
            }

    def _count_drop(self) -> None:
        with self._counts_lock:
            self._dropped += 1

    def _sender_loop(self) -> None:
        while True:
            batch = self._take_batch()
            if batch:
                self._send_batch(batch)
            elif self._stopping.is_set():
                return

    def _take_batch(self) -> list[_Outgoing]:
        """Wait briefly for one sample, then take what is queued, up to the batch size."""
        try:
            batch = [self._queue.get(timeout=0.05)]
        except queue.Empty:
            return []
        # Draining many per wake-up keeps the per-sample cost to a queue pop and a put.
        while len(batch) < self._batch_size:
            try:
                batch.append(self._queue.get_nowait())
            except queue.Empty:
                break
        return batch

    def _send_batch(self, batch: list[_Outgoing]) -> None:
        sent = failed = 0
        for item in batch:
            try:
                self._publisher(item.key).put(item.payload)
                sent += 1
            except zenoh.ZError as exc:
                failed += 1
                # Once per key: a dead link fails every sample, and stats() has the count.
                if item.key not in self._failed_keys:
                    self._failed_keys.add(item.key)
                    _log.warning("zenoh put on %s failed: %s", item.key, _zerror_text(exc))
        with self._counts_lock:
            self._published += sent
            self._failed += failed

    def _publisher(self, key: str) -> zenoh.Publisher:
        publisher = self._publishers.get(key)
        if publisher is None:
            # BLOCK: congestion is absorbed by our own queue, where drops are counted, instead
            # of being dropped silently inside Zenoh.
            publisher = self._session.declare_publisher(
                key,
                encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            self._publishers[key] = publisher
        return publisher

    # -- setpoints in, state out ---------------------------------------------------------------

    def on_setpoint(self, callback: SetpointCallback) -> None:
        """Call ``callback(looper, payload, error)`` for every setpoint put on any looper.

        A good setpoint gives ``(n, {"theta_deg": ..., "sigma_mpa": ...}, None)``; a bad payload
        gives ``(n, None, "one-line reason")``, and a key whose looper chunk is no number
        ``(None, None, "one-line reason")``, so the caller can publish an ``input_refused`` event.
        The callback runs on a Zenoh worker thread.
        """

        def handle(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            key = str(sample.key_expr)
            looper = keys.parse_setpoint_key(key, self._mill)
            if looper is None:
                chunk = keys.setpoint_key_looper_chunk(key)
                _run_guarded(callback, None, None, f"looper: {shown(chunk)} in the key is not a looper number")
                return
            try:
                payload, error = codec.decode_setpoint(sample.payload.to_bytes()), None
            except MillsimError as exc:
                payload, error = None, str(exc)
            _run_guarded(callback, looper, payload, error)

        self._subscribers.append(self._session.declare_subscriber(keys.setpoint_wildcard(self._mill), handle))

    def serve_state(self, callback: StateCallback) -> None:
        """Answer queries on the state key with the JSON of ``callback()``; replaces any earlier one."""
        state_key = keys.state(self._mill)

        def answer(query: zenoh.Query) -> None:
            with query:  # dropping the query finalises it, so the querier does not wait for timeout
                try:
                    payload = codec.encode(callback())
                except Exception as exc:  # noqa: BLE001 - a failing snapshot must reach the querier
                    _log.exception("state snapshot failed")
                    query.reply_err(codec.encode({"error": f"{type(exc).__name__}: {exc}"}))
                    return
                query.reply(state_key, payload, encoding=zenoh.Encoding.APPLICATION_JSON)

        if self._queryable is not None:
            self._queryable.undeclare()
        self._queryable = self._session.declare_queryable(state_key, answer, complete=True)

    # -- lifetime ------------------------------------------------------------------------------

    def close(self, drain_timeout_s: float = 5.0) -> None:
        """Send what is queued (up to `drain_timeout_s`), undeclare everything, close the session.

        Idempotent.
        """
        if self._closed:
            return
        self._closed = True
        self._stopping.set()
        self._sender.join(timeout=drain_timeout_s)
        if self._sender.is_alive():
            _log.warning("zenoh bus sender still busy after %.1f s; closing anyway", drain_timeout_s)
        for entity in [*self._publishers.values(), *self._subscribers, self._queryable, self._token]:
            if entity is not None:
                entity.undeclare()
        self._publishers.clear()
        self._subscribers.clear()
        self._queryable = None
        self._session.close()
        # Closing the session unblocks a put stuck on a dead link, so this join is short.
        self._sender.join(timeout=drain_timeout_s)
        self._count_unsent()

    def _count_unsent(self) -> None:
        # Samples queued while the bus was closing were never sent: count them as drops.
        unsent = 0
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
            unsent += 1
        with self._counts_lock:
            self._dropped += unsent

    def __enter__(self) -> ZenohBus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


@contextlib.contextmanager
def subscription(
    key_expr: str, on_message: Callable[[str, dict[str, Any]], None], connect: Sequence[str]
) -> Iterator[None]:
    """``on_message(key, payload)`` for every sample on ``key_expr`` while the block runs, from a peer session that
    listens nowhere and meets only ``connect`` (what ``millsim watch`` reads the mill with)."""
    _init_zenoh_log()
    try:
        session = zenoh.open(build_config("peer", listen=[], connect=connect))
    except zenoh.ZError as exc:
        raise BusError(f"cannot open zenoh session (connect={list(connect)}): {_zerror_text(exc)}") from None

    def handle(sample: zenoh.Sample) -> None:
        try:
            payload = codec.decode(sample.payload.to_bytes())
        except ValueError:
            return  # not a millsim message: nothing to show
        _run_guarded(on_message, str(sample.key_expr), payload)

    subscriber = session.declare_subscriber(key_expr, handle)
    try:
        yield
    finally:
        subscriber.undeclare()
        session.close()


def _run_guarded(callback: Callable[..., None], *args: Any) -> None:
    # An exception escaping into Zenoh's worker thread would only be printed; log it with context.
    try:
        callback(*args)
    except Exception:  # noqa: BLE001 - thread boundary, see above
        _log.exception("zenoh callback failed for %r", args[:1])
