"""``Preflight.service``'s early return once a board's parameters are judged (every tick after the first seconds)
against the full method it short-cuts, kept verbatim below: over random runs of link drops, reboots, parameter
answers (values, DOES_NOT_EXIST errors), AUTOPILOT_VERSIONs (a new identity re-judges the board) and time, both give
the same requests on the link, the same events and the same board and fetch state after every tick."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.app.preflight import IDENTITY_REQUEST_INTERVAL_NS, MSG_ID_AUTOPILOT_VERSION, Preflight
from spero_onboard.config.schema import PreflightConfig
from spero_onboard.core.messages import Event
from spero_onboard.px4.board import kind_of
from spero_onboard.px4.params import ParamSpec, ParamType
from spero_onboard.px4.preflight import FetchStates, check_params

_SPECS = [
    ParamSpec("MPC_XY_P", 0.95, ParamType.REAL32, essential=True),
    ParamSpec("SYS_AUTOSTART", 4001.0, ParamType.INT32),
    ParamSpec("EKF2_EV_CTRL", 15.0, ParamType.INT32, essential=True),
]


def _reference_service(self: Preflight, session: Any, now_ns: int) -> None:
    """``Preflight.service`` before the early return (verbatim)."""
    if not self.cfg.require_params:
        return
    board = self.boards[session.name]
    if not board.fetch.names:
        return
    now_s = now_ns / 1e9
    if not session.link_up(now_ns):
        return
    reboots = session.telemetry.reboots
    if not board.started or reboots != board.reboots_seen:
        board.fetch.start(now_s)
        board.started = True
        board.reboots_seen = reboots
        board.report = None
        board.reported = False
    last = board.last_identity_request_ns
    if board.identity is None and (last is None or now_ns - last >= IDENTITY_REQUEST_INTERVAL_NS):
        session.request_message(MSG_ID_AUTOPILOT_VERSION, now_ns)
        board.last_identity_request_ns = now_ns
    for name in board.fetch.due(now_s):
        session.request_param(name, now_ns)
    if board.fetch.state is not FetchStates.RUNNING and board.report is None:
        f = board.fetch
        board.report = check_params(board.specs, f.values, board.fc, board=kind_of(board.identity), unknown=f.unknown)
    if board.report is not None and not board.reported:
        board.reported = True
        if board.report.ok:
            self.events.append(Event("info", board.report.summary()))
        for line in board.report.statustext_lines():
            self.events.append(Event("warning", line))


@dataclass
class _Session:
    """What ``Preflight.service`` uses of an ``FcSession``: the link state, the reboots, the two requests."""

    name: str
    up: bool = True
    telemetry: SimpleNamespace = field(default_factory=lambda: SimpleNamespace(reboots=0))
    sent: list[tuple[str, object, int]] = field(default_factory=list)

    def link_up(self, now_ns: int) -> bool:
        return self.up

    def request_message(self, msg_id: int, now_ns: int) -> None:
        self.sent.append(("message", msg_id, now_ns))

    def request_param(self, name: str, now_ns: int) -> None:
        self.sent.append(("param", name, now_ns))


def _msg(kind: str, **fields: object) -> Any:
    return SimpleNamespace(get_type=lambda: kind, **fields)


_IDENTITIES = [  # (board_version, vendor_id, product_id, flight_sw_version): a SITL board, a real one
    (0, 0, 0, 0x010E0000),
    (0x00320000, 0x26AC, 0x0032, 0x010E00FF),
]
_STEP = st.tuples(
    st.integers(min_value=1, max_value=400),  # ms to this tick
    st.booleans(),  # link up
    st.integers(min_value=0, max_value=30),  # < 1: a reboot before this tick
    st.lists(
        st.one_of(
            st.tuples(st.just("value"), st.integers(0, 3), st.sampled_from([0.95, 4001.0, 15.0, 1.0])),
            st.tuples(st.just("error"), st.integers(0, 3), st.sampled_from([1, 2])),
            st.tuples(st.just("version"), st.integers(0, 1), st.just(0.0)),
        ),
        max_size=3,
    ),
)


def _board_state(pf: Preflight) -> list[object]:
    out: list[object] = []
    for b in pf.boards.values():
        f = b.fetch
        pending = {n: (p.requests, p.last_request_s) for n, p in f._pending.items()}
        out.append((b.report, b.reported, b.started, b.reboots_seen, b.identity, b.last_identity_request_ns))
        out.append((dict(f.values), set(f.unknown), pending, set(f._given_up), f._started_s, f._timed_out, f.state))
    return out


def _deliver(pf: Preflight, link: str, what: tuple[str, int, float]) -> None:
    kind, i, x = what
    names = [s.name for s in _SPECS] + ["NOT_OURS"]
    if kind == "value":
        ptype = 9 if i == 0 else 6
        raw = x if ptype == 9 else float(int(x))
        pf.on_message(link, _msg("PARAM_VALUE", param_id=names[i].encode(), param_value=raw, param_type=ptype))
    elif kind == "error":
        pf.on_message(link, _msg("PARAM_ERROR", param_id=names[i].encode(), error=int(x)))
    else:
        bv, vid, pid, sw = _IDENTITIES[i]
        pf.on_message(
            link,
            _msg("AUTOPILOT_VERSION", board_version=bv, vendor_id=vid, product_id=pid, flight_sw_version=sw),
        )


def _run(steps: list[tuple[int, bool, int, list[tuple[str, int, float]]]]) -> int:
    cfg = PreflightConfig(param_timeout_s=2.0)
    fast = Preflight(cfg, _SPECS, _SPECS[:1], param_interval_s=0.3, param_retries=2)
    ref = Preflight(cfg, _SPECS, _SPECS[:1], param_interval_s=0.3, param_retries=2)
    sessions = {"fc1": (_Session("fc1"), _Session("fc1")), "fc2": (_Session("fc2"), _Session("fc2"))}
    now_ns, settled = 0, 0
    for dt_ms, up, reboot, msgs in steps:
        now_ns += dt_ms * 1_000_000
        for name, (sf, sr) in sessions.items():
            for s in (sf, sr):
                s.up = up if name == "fc1" else not up or dt_ms % 2 == 0
                s.telemetry.reboots += reboot < 1
            for m in msgs:
                _deliver(fast, name, m)
                _deliver(ref, name, m)
            settled += fast.boards[name].reported
            fast.service(sf, now_ns)  # type: ignore[arg-type]  # the stand-in session
            _reference_service(ref, sr, now_ns)
            assert sf.sent == sr.sent
        assert fast.drain_events() == ref.drain_events()
        assert _board_state(fast) == _board_state(ref)
    return settled


@settings(max_examples=300, deadline=None)
@given(st.lists(_STEP, max_size=40))
def test_service_with_the_early_return_is_the_full_service(steps: list[Any]) -> None:
    _run(steps)


def test_a_settled_board_sends_nothing_more_and_a_reboot_or_a_new_identity_starts_again() -> None:
    answers = [("value", 0, 0.95), ("value", 1, 4001.0), ("value", 2, 15.0), ("version", 0, 0.0)]
    steps: list[Any] = [(100, True, 5, []), (10, True, 5, answers)]  # the fetch starts, the board answers
    steps += [(10, True, 5, [])] * 50  # the early return from here on
    steps += [(10, True, 0, [])] + [(400, True, 5, [])] * 8  # a reboot: the fetch again, then a timeout
    steps += [(10, True, 5, [("version", 1, 0.0)])] + [(10, True, 5, [])] * 5  # another board: judged again
    assert _run(steps) > 2 * 50  # both boards
