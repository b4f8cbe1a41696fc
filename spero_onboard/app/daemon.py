"""``spero-onboard run``: the daemon. One asyncio TaskGroup; every connection an ``async with``.

Startup: build every piece from the config (the flight-mode core refuses unstable gains), open the FC
links (pymavlink), the mocap source and the ground link, then tick: on the SystemClock at
``control.loop_hz`` (overruns and late ticks counted), or under ``[sim] lockstep`` on a ManualClock set
by the sim's tick datagrams. An FC link whose read fails (LinkError) is dropped by its session and
reopened alone by its own task every ``reconnect_s`` while the tick goes on with everything else (the
flight-mode core sees that link down); the reconnect loop outside the TaskGroup reopens every connection
only when something else fails, while the daemon core (state, telemetry memory) lives on.

SIGTERM (or SIGINT): disarmed -> stop cleanly (actuators to safe values, flush); armed -> keep
controlling, say so loudly (STATUSTEXT + log), stop when disarmed, or at once on a second SIGTERM, after
driving the actuators to safe values.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from spero_onboard import __version__
from spero_onboard.app import startup_phases
from spero_onboard.app.build import build_core
from spero_onboard.app.core import DaemonCore
from spero_onboard.app.lockstep import LockstepPort, TickRequest
from spero_onboard.app.notify import Notifier
from spero_onboard.app.ports import InputRecorder, NullRecorder
from spero_onboard.app.preflight import LoopHealth
from spero_onboard.app.state_file import DaemonLock, StateFile
from spero_onboard.config.schema import Config, LinkConfig
from spero_onboard.core.clock import Clock, ManualClock, SystemClock
from spero_onboard.core.messages import Event
from spero_onboard.core.states import FlightState
from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.ground.config import load_keys
from spero_onboard.links.mavlink_port import MavlinkPort, load_signing_key
from spero_onboard.links.port import ClosedPort, FrameLog
from spero_onboard.links.session import FcSession
from spero_onboard.mocap.source import MocapSource, open_source
from spero_onboard.mocap.types import MocapSample
from spero_onboard.px4.params import load_params

if TYPE_CHECKING:
    from spero_onboard.ground.link import GroundLink

log = logging.getLogger("spero_onboard.daemon")

LOCKSTEP_POLL_S = 0.2  # how often the lockstep loop looks at the stop flag while waiting for a tick
MOCAP_READS_PER_WAKE = 32  # mocap datagrams per reader wake-up: a flood costs the loop at most this per turn
MOCAP_READ_CHUNK = 2  # read and handled this many at a time; in real time the reader yields when the tick is due
MOCAP_YIELD_BEFORE_NS = 300_000  # ... or this close to it (two datagrams take ~0.2 ms here): the tick starts on time
OVERRUN_WINDOW = 200  # ticks in the recent-overrun fraction


@runtime_checkable
class DeferredLogs(Protocol):
    """Logs that can queue a tick's records and write them later (spero_onboard/logs FlightLogs)."""

    deferred: bool

    def write_deferred(self) -> None: ...


@dataclass(slots=True)
class StopControl:
    """SIGTERM bookkeeping: the first asks to stop (honoured once disarmed), the second forces it."""

    requests: int = 0
    announced: bool = False

    def request(self) -> None:
        self.requests += 1

    @property
    def forced(self) -> bool:
        return self.requests >= 2


@dataclass(slots=True)
class Daemon:
    cfg: Config
    config_hash: str = ""
    dry_run: bool = False
    frame_log: FrameLog | None = None  # tlog hook (logs/ builds the writer)
    recorder: InputRecorder = field(default_factory=NullRecorder)
    notifier: Notifier = field(default_factory=Notifier)
    wall_clock_s: Callable[[], float] = time.time
    clock: Clock = field(init=False)
    core: DaemonCore = field(init=False)
    stop: StopControl = field(default_factory=StopControl)
    reconnects: int = 0
    _durations: deque[bool] = field(default_factory=lambda: deque(maxlen=OVERRUN_WINDOW))
    _recent_overruns: int = 0  # sum(_durations), kept as ticks enter and leave the window (_note_duration)
    _overruns: int = 0
    _late: int = 0
    _ready_sent: bool = False
    _fatal: Exception | None = None  # a bug raised in the mocap callback, re-raised by the next tick
    _tick_due_ns: int | None = None  # real time: when the next tick is due (the mocap reader yields to it)

    def __post_init__(self) -> None:
        cfg = self.cfg
        lockstep = cfg.sim.lockstep_address() if cfg.sim is not None else None
        self.clock = ManualClock(0) if lockstep is not None else SystemClock()
        self.core = build_core(  # raises StabilityError for gains that fail the stability check
            cfg,
            mocap=_NoMocap(),
            fc1_port=ClosedPort("fc1"),
            fc2_port=ClosedPort("fc2"),
            fc1_params=load_params(cfg.px4.param_file(1)),
            fc2_params=load_params(cfg.px4.param_file(2)),
            start_ns=self.clock.monotonic_ns(),
            recorder=self.recorder,
            state_file=StateFile(cfg.daemon.state_file),
            dry_run=self.dry_run or cfg.daemon.dry_run,
            version=__version__,
            config_hash=self.config_hash,
            wall_clock_s=self.wall_clock_s,
        )

    # --- the whole run ----------------------------------------------------------------------------
    async def run(self) -> int:
        lock = DaemonLock(self.cfg.daemon.state_file)  # tells px4 check that the boards' links are ours
        if not lock.acquire() and self.cfg.daemon.state_file:
            log.warning("%s.lock: held by another process or not writable", self.cfg.daemon.state_file)
        try:
            return await self._run()
        finally:
            lock.release()

    async def _run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self._on_signal)
        try:
            while True:
                failed: list[BaseException] = []
                try:
                    await self._connected_run()
                except* LinkError as group:
                    failed = list(group.exceptions)
                if not failed:
                    return 0
                for exc in failed:
                    log.error("%s; reconnecting in %.1f s", exc, self.cfg.fc1.reconnect_s)
                self.reconnects += 1
                self._event(Event("critical", f"link failed: {failed[0]}; reconnecting"))
                if self.stop.requests and not self._armed():
                    return 0
                await asyncio.sleep(min(self.cfg.fc1.reconnect_s, self.cfg.fc2.reconnect_s))
        finally:
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.remove_signal_handler(sig)
            self.notifier.close()

    async def _connected_run(self) -> None:
        cfg = self.cfg
        async with contextlib.AsyncExitStack() as stack:
            links = [
                (session, lc, load_signing_key(lc.signing_key_file) if lc.signing_key_file else None)
                for session, lc in ((self.core.fc1, cfg.fc1), (self.core.fc2, cfg.fc2))
            ]  # a bad key file is a config error at start, before anything opens
            source = open_source(cfg.mocap, self.core.decoder)
            if isinstance(source, contextlib.AbstractAsyncContextManager):
                await stack.enter_async_context(source)  # the sources are async context managers
            else:
                stack.callback(source.close)
            self.core.mocap = source
            stack.callback(self._unset_mocap)
            lockstep = cfg.sim is not None and cfg.sim.lockstep_address() is not None
            if not lockstep:  # in lockstep the sim's SPAT marks say when mocap is read (sim time)
                self._watch_mocap(stack, source)
            if cfg.ground is not None and self.core.ground is None:
                self.core.ground = await stack.enter_async_context(_open_ground(cfg, self.config_hash))
                stack.callback(self._unset_ground)
            lockstep_port = None
            if cfg.sim is not None and cfg.sim.lockstep_address() is not None:
                host, port_no = cfg.sim.lockstep_address() or ("127.0.0.1", 0)
                lockstep_port = LockstepPort(host, port_no)
                stack.callback(lockstep_port.close)
                stack.callback(self._say_lockstep, lockstep_port)
            async with asyncio.TaskGroup() as tg:
                # each FC link is kept open by its own task (``_keep_link``), created before the tick so
                # the first open happens before the first tick: a link that fails is reopened alone, while
                # the tick goes on with the other link, the mocap and the ground link
                keepers = [tg.create_task(self._keep_link(s, lc, key), name=f"link-{s.name}") for s, lc, key in links]
                loop = self._lockstep_loop(lockstep_port) if lockstep_port is not None else self._realtime_loop()
                await tg.create_task(loop, name="tick")
                self._shutdown()  # the last commands go out while the links are still open
                for k in keepers:
                    k.cancel()

    def _link_failed(self, session: FcSession, lc: LinkConfig, exc: LinkError) -> None:
        self.reconnects += 1
        log.error("%s; reopening %s in %.1f s", exc, session.name, lc.reconnect_s)
        self._event(Event("critical", f"{session.name} link failed: {exc}; reopening in {lc.reconnect_s:.1f} s"))

    def _report_failure(self, session: FcSession, lc: LinkConfig) -> None:
        if session.failure is not None:
            self._link_failed(session, lc, session.failure)

    async def _keep_link(self, session: FcSession, lc: LinkConfig, key: bytes | None) -> None:
        """Keep ``session``'s link open: ``async with`` the port until the tick reports a failed read
        (``FcSession.on_failure``: the session has already swapped in a ``ClosedPort``), then reopen it
        every ``reconnect_s`` until it opens. The reconnect loop sits outside the ``async with``."""
        failed = asyncio.Event()
        session.on_failure = lambda _exc: failed.set()  # in the tick: only wake this task
        try:
            while True:
                try:
                    async with MavlinkPort(session.name, lc.url, lc.system_id, baud=lc.baud, signing_key=key,
                                           frame_log=self.frame_log, peer=lc.peer or None) as port:  # fmt: skip
                        session.port = port
                        session.failure = None
                        if not any(isinstance(s.port, ClosedPort) for s in (self.core.fc1, self.core.fc2)):
                            startup_phases.mark("links open")
                        await failed.wait()
                        self._report_failure(session, lc)  # said here, outside the tick
                except LinkError as exc:  # could not open it
                    self._link_failed(session, lc, exc)
                finally:
                    session.port = ClosedPort(session.name)
                failed.clear()
                await asyncio.sleep(lc.reconnect_s)
        finally:
            session.on_failure = None

    def _unset_mocap(self) -> None:
        self.core.mocap = _NoMocap()

    def _watch_mocap(self, stack: contextlib.AsyncExitStack, source: MocapSource) -> None:
        """Mocap is handled as it arrives: the loop calls ``_mocap_readable`` when a socket is readable, or
        zenoh's thread asks it to (``call_soon_threadsafe``, once per batch: the source keeps a bounded queue)."""
        loop = asyncio.get_running_loop()
        fds = list(source.filenos())
        for fd in fds:
            loop.add_reader(fd, self._mocap_callback)
            stack.callback(loop.remove_reader, fd)

        def wake() -> None:  # zenoh's thread
            loop.call_soon_threadsafe(self._mocap_callback)

        source.set_waker(wake)
        stack.callback(source.set_waker, None)

    def _mocap_callback(self) -> None:
        """``_mocap_readable`` as the loop's callback. A bad datagram never raises (``on_mocap`` contains it); an
        exception here is a bug, which asyncio would only log: the safe values go out at once and the next tick
        re-raises it, so the process stops as it does for a bug in the tick (``_one_tick``)."""
        try:
            self._mocap_readable()
        except Exception as exc:
            if self._fatal is None:
                self._fatal = exc
                self._fail_safe(self.clock.monotonic_ns(), exc)

    def _mocap_readable(self) -> None:
        """The mocap reader: at most MOCAP_READS_PER_WAKE datagrams, read MOCAP_READ_CHUNK at a time and each
        handled at once (``on_mocap``: ODOMETRY to both FCs), stamped with the daemon clock when read. The loop's
        reader callback in real time, where it also stops when the tick is (nearly) due (what it did not read
        waits in the socket, whose overflow the kernel counts): a flood is read in bounded turns and never delays
        the tick or the kill by more than one chunk. In lockstep called at each SPAT (no tick deadline: the same
        datagrams every run)."""
        source, clock, on_mocap = self.core.mocap, self.clock, self.core.on_mocap
        due = self._tick_due_ns
        handled = 0
        while handled < MOCAP_READS_PER_WAKE:
            batch = source.read(MOCAP_READ_CHUNK)
            if not batch:
                return
            now_ns = clock.monotonic_ns()
            for data, sender in batch:
                on_mocap(data, now_ns, sender)
            handled += len(batch)
            if len(batch) < MOCAP_READ_CHUNK:
                return
            if due is not None and clock.monotonic_ns() >= due - MOCAP_YIELD_BEFORE_NS:
                return  # the tick first: what waits in the socket is read after it

    def _unset_ground(self) -> None:
        self.core.ground = None

    # --- tick loops -----------------------------------------------------------------------------------
    async def _realtime_loop(self) -> None:
        period_ns = round(1e9 / self.cfg.control.loop_hz)
        next_ns = self.clock.monotonic_ns()
        while True:
            start = self.clock.monotonic_ns()
            if start - next_ns > period_ns:
                self._late += 1
                next_ns = start  # do not try to catch up with a burst of ticks
            self._one_tick(start)
            if self._should_stop():
                return
            end = self.clock.monotonic_ns()
            overran = end - start > period_ns
            self._overruns += overran
            self._note_duration(overran)
            next_ns += period_ns
            self._tick_due_ns = next_ns
            await asyncio.sleep(max(0.0, (next_ns - self.clock.monotonic_ns()) / 1e9))

    async def _lockstep_loop(self, port: LockstepPort) -> None:
        clock = self.clock
        assert isinstance(clock, ManualClock)
        # the flight logs queue what a tick (and the mocap arrivals before it) gives them and write it after SPDN,
        # while the sim steps
        logs = self.recorder if isinstance(self.recorder, DeferredLogs) else None
        if logs is not None:
            logs.deferred = True
        sent = (0, 0)
        last_tick: TickRequest | None = None
        try:
            while True:
                got = await port.next_tick(LOCKSTEP_POLL_S)
                if got is None:
                    if self._should_stop():
                        return
                    continue
                req, addr = got
                if (  # ``req == last_tick`` written out: the dataclass __eq__ is a Python call, ~2 a tick
                    last_tick is not None  # (tests/unit/test_lockstep_fast.py checks the loop against ==)
                    and req.t_ns == last_tick.t_ns
                    and req.seq == last_tick.seq
                    and req.arrival == last_tick.arrival
                    and req.counted == last_tick.counted
                ):
                    # the sim resends its first tick until it is answered: a copy that waited in the socket is
                    # answered again, not ticked twice
                    port.repeats += 1
                elif req.t_ns < clock.monotonic_ns():
                    port.backwards += 1
                elif req.arrival:  # SPAT (SPAE): the mocap datagrams the sim just sent arrive now
                    clock.set_ns(req.t_ns)
                    tx0 = self._fc_tx() if req.counted else (0, 0)
                    self._mocap_readable()
                    if req.counted:  # SPAC says what it sent, so the sim tells it from the tick's frames
                        tx1 = self._fc_tx()
                        sent = (tx1[0] - tx0[0], tx1[1] - tx0[1])
                else:
                    clock.set_ns(req.t_ns)
                    self._one_tick(req.t_ns)
                    last_tick = req
                port.done(req, addr, sent)
                sent = (0, 0)
                # the logs wait for a moment the sim does not wait for: not after SPAK (the tick follows at once),
                # not while the sim's SPAE waits behind SPDN (it is answered first)
                if logs is not None and (req.counted or not (req.arrival or port.pending())):
                    logs.write_deferred()
                if self._should_stop():
                    return
        finally:
            if logs is not None:
                logs.deferred = False  # writes anything still queued

    def _fc_tx(self) -> tuple[int, int]:
        """The datagrams FC1's and FC2's links have sent so far (the sim's SPAC counts): each port's
        ``tx_count()``, its ``counters()["tx"]`` without copying the counters (tests/unit/test_links_tx_count.py)."""
        core = self.core
        return core.fc1.port.tx_count(), core.fc2.port.tx_count()

    def _note_duration(self, overran: bool) -> None:
        """One tick into the recent-overrun window (the oldest leaves it once full): the count kept, not summed
        over the OVERRUN_WINDOW ticks at every tick."""
        durations = self._durations
        if len(durations) == durations.maxlen:
            self._recent_overruns -= durations[0]
        durations.append(overran)
        self._recent_overruns += overran

    def _one_tick(self, now_ns: int) -> None:
        core = self.core
        durations = self._durations
        recent = self._recent_overruns / len(durations) if durations else 0.0
        core.loop = LoopHealth(core.counters.ticks, self._overruns, self._late, recent)
        if self._fatal is not None:
            raise self._fatal  # a bug in the mocap callback: already driven to the safe values there
        try:
            core.tick(now_ns)  # a bad input is contained inside the tick (DaemonCore._contained)
        except Exception as exc:  # anything else is a bug: safe values while the links are open, then exit
            self._fail_safe(now_ns, exc)
            raise
        if core.resumed and not self._ready_sent:
            self._ready_sent = True
            self.notifier.ready(f"in control: {core.state.name}")
            startup_phases.mark("in control")
            # everything built so far (modules, pymavlink's message classes, the config, the core) lives as long
            # as the process: moved out of the collector's reach, a full collection takes microseconds instead of
            # ~15 ms here, so the collector no longer shows in the tick's jitter (issue 16)
            gc.freeze()
            log.info("in control: %s", core.state.name)
            log.info("start-up phases (CLOCK_MONOTONIC s): %s", startup_phases.summary())
        healthy = core.resumed and recent <= self.cfg.preflight.max_overrun_fraction
        if healthy:  # on the daemon's clock: the wall's on the rig, the sim's simulated time in lockstep
            self.notifier.tick_healthy(self.clock.monotonic_ns() / 1e9)
        if self.stop.requests and not self.stop.forced and self._armed() and not self.stop.announced:
            self.stop.announced = True
            text = "SIGTERM while ARMED: still in control; stop when disarmed or on a 2nd SIGTERM"
            log.warning(text)
            self._event(Event("critical", text))

    def _should_stop(self) -> bool:
        if not self.stop.requests:
            return False
        return self.stop.forced or not self._armed()

    def _armed(self) -> bool:
        core = self.core
        state = core.state
        boards = core.fc1.telemetry.armed or core.fc2.telemetry.armed
        return boards or state not in (FlightState.DISARMED, FlightState.KILL)

    def _on_signal(self) -> None:
        self.stop.request()
        log.warning("stop requested (%d)", self.stop.requests)

    def _event(self, ev: Event) -> None:
        self.core.announce(self.clock.monotonic_ns(), ev)

    def _fail_safe(self, now_ns: int, exc: Exception) -> None:
        """An unexpected exception in the tick: say it, drive every actuator to its safe value (the links are
        still open), and let the exception end the process (exit 1: systemd restarts it, and the restarted
        daemon resumes from the boards' real state). Nothing here may raise over the original error."""
        log.critical("internal error in the tick: %s: %s", type(exc).__name__, exc, exc_info=exc)
        try:
            self.core.announce(now_ns, Event("emergency", f"internal error {type(exc).__name__}: {exc}"[:200]))
        except Exception:  # saying it failed too: the safe values matter more
            log.exception("could not announce the internal error")
        try:
            self.core.safe_stop(now_ns)
        except Exception:
            log.exception("could not drive the actuators to their safe values")

    def _say_lockstep(self, port: LockstepPort) -> None:
        log.info("lockstep: %d ticks run, %d repeated ticks answered again, %d ticks backwards, %d bad datagrams",
                 self.core.counters.ticks, port.repeats, port.backwards, port.bad_datagrams)  # fmt: skip

    def _shutdown(self) -> None:
        now = self.clock.monotonic_ns()
        self.notifier.stopping("stopping")
        self.core.safe_stop(now)
        log.info("stopped cleanly in %s", self.core.state.name)


class _NoMocap:
    """The mocap source before it is opened: nothing to read."""

    def filenos(self) -> list[int]:
        return []

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        return None

    def read(self, max_n: int) -> list[tuple[bytes, str]]:
        return []

    def service(self, now_ns: int) -> None:
        return None

    def poll(self, now_ns: int) -> list[MocapSample]:
        return []

    def close(self) -> None:
        return None

    def counters(self) -> dict[str, int]:
        return {}


def _open_ground(cfg: Config, config_hash: str) -> GroundLink:
    from spero_onboard.ground.link import GroundLink  # zenoh: imported only when a ground link is configured

    assert cfg.ground is not None
    try:
        keys = load_keys(cfg.ground)  # checked with the config already: a file changed since is a config error
    except ValueError as exc:
        raise ConfigError([str(exc)]) from exc
    vehicle = cfg.ground.vehicle or cfg.vehicle
    replay_file = cfg.ground.replay_file or str(Path(cfg.daemon.state_file).with_name("ground-replay.json"))
    return GroundLink(cfg.ground, vehicle, keys, replay_file=replay_file, config_hash=config_hash)
