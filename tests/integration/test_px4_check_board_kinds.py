"""``px4 check`` against PX4 as it really is (issue 17), over loopback UDP against the emulated boards running
in real time: a SITL (no board-only names, PARAM_ERROR for a name it lacks, its own airframe) passes once
the files are loaded and it rebooted; a Pixhawk 6X flags a board-only name that is missing; a loaded
reboot-required parameter is "set, reboot needed"; "navigating" comes from ESTIMATOR_STATUS, not from
LOCAL_POSITION_NED arriving; a second tool on a board's UDP port gets nothing and says why; and the check
refuses while the daemon holds its lock."""

from __future__ import annotations

import pytest

from sim.px4 import Fc1Board, Fc2Board, ParamStore, default_params_path, load_params_file
from sim.px4.params import ParamEntry
from spero_onboard.app.state_file import DaemonLock
from spero_onboard.px4 import cli_check
from spero_onboard.px4.board import BoardKind
from spero_onboard.px4.metadata import lookup
from tests.conftest import free_udp_port
from tests.integration.test_px4_check_boards import RealTimeBoard, _check_args

pytestmark = pytest.mark.integration


def px4_defaults(fc: int) -> ParamStore:
    """A board fresh from PX4: the file's names at PX4's defaults (SITL's rcS sets MAV_SYS_ID to its instance)."""
    entries = [
        ParamEntry(e.name, e.value if e.name == "MAV_SYS_ID" else float(meta.default), e.type_id)
        for e in load_params_file(default_params_path(f"fc{fc}"))
        if (meta := lookup(e.name)) is not None
    ]
    return ParamStore(entries)


def sitl(fc: int, onboard_port: int) -> Fc1Board | Fc2Board:
    """A SITL whose onboard link sends to 127.0.0.1:``onboard_port`` (PX4's ``mavlink start -o``): a tool
    listening there (``udpin``) is the same partner on every run."""
    remote = ("127.0.0.1", onboard_port)
    if fc == 1:
        return Fc1Board(port=free_udp_port(), params=px4_defaults(1), board_kind=BoardKind.SITL, remote=remote)
    return Fc2Board(port=free_udp_port(), params=px4_defaults(2), board_kind=BoardKind.SITL, remote=remote)


def run_check(capsys: pytest.CaptureFixture[str], fc: int, url: str, *extra: str) -> tuple[int, str]:
    code = cli_check.run(_check_args([f"--fc{fc}", url, "--timeout", "6", "--all", *extra]))
    return code, capsys.readouterr().out


def fresh(fc: int) -> Fc1Board | Fc2Board:
    params = ParamStore(load_params_file(default_params_path(f"fc{fc}")))
    return Fc1Board(port=free_udp_port(), params=params) if fc == 1 else Fc2Board(port=free_udp_port(), params=params)


def _row(out: str, name: str) -> str:
    return next(line for line in out.splitlines() if f" {name} " in line)


@pytest.mark.parametrize("fc", [1, 2])
def test_sitl_passes_once_the_file_is_loaded_and_it_rebooted(capsys: pytest.CaptureFixture[str], fc: int) -> None:
    onboard = free_udp_port()
    url = f"udpin:127.0.0.1:{onboard}"
    with RealTimeBoard(sitl(fc, onboard)) as rt:
        code, out = run_check(capsys, fc, url)
        assert code == 1  # PX4's defaults are not the file
        assert "board: PX4 SITL" in out
        assert "n/a (SITL: board-only)" in _row(out, "MAV_1_CONFIG")  # absent on SITL, not an error
        code, out = run_check(capsys, fc, url, "--load")
        assert code == 1, out
        assert "SET, REBOOT NEEDED" in _row(out, "EKF2_HGT_REF")  # PX4 applies it at the next boot only
        assert rt.board.params.get("EKF2_HGT_REF", -1) == 1  # the emulated PX4 still uses baro height
    # a read-only check cannot see a PARAM_SET made since the board booted (PX4 reports nothing of it), so the
    # reboot belongs to the same run that loads: --load --reboot
    onboard = free_udp_port()
    url = f"udpin:127.0.0.1:{onboard}"
    with RealTimeBoard(sitl(fc, onboard)) as rt:
        code, out = run_check(capsys, fc, url, "--load", "--reboot")
        assert rt.board.reboot_count == 1
        assert code == 0, out
        assert rt.board.params.get("EKF2_HGT_REF", -1) == 3
        if fc == 2:
            assert _row(out, "SYS_AUTOSTART").split()[-1] == "ok"  # 10043: SITL's standard VTOL
            assert rt.board.params.get("SYS_AUTOSTART", 0) == 10043  # never set to 13000 (rcS would reset all)


def test_pixhawk_6x_flags_a_missing_board_only_name(capsys: pytest.CaptureFixture[str]) -> None:
    params = ParamStore(load_params_file(default_params_path("fc1")))
    params.drop(["MAV_1_CONFIG"])
    with RealTimeBoard(Fc1Board(port=free_udp_port(), params=params, board_kind=BoardKind.PIXHAWK_6X)) as rt:
        code, out = run_check(capsys, 1, f"udpout:127.0.0.1:{rt.board.port}")
    assert code == 1
    assert "board: Pixhawk 6X" in out
    assert _row(out, "MAV_1_CONFIG").split()[-1] == "UNKNOWN"  # PARAM_ERROR DOES_NOT_EXIST from the board
    assert "ARMING REFUSED" in out


def test_misspelt_non_essential_name_fails_the_check(capsys: pytest.CaptureFixture[str], tmp_path: object) -> None:
    text = default_params_path("fc2").read_text().replace("VT_ARSP_TRANS", "VT_ARSP_TRNS")
    path = tmp_path / "fc2.params"  # type: ignore[operator]
    path.write_text(text)
    cfg = tmp_path / "onboard.toml"  # type: ignore[operator]
    cfg.write_text(f'[px4]\nfc2_params = "{path}"\n[daemon]\nstate_file = "{tmp_path}/state.json"\n')
    with RealTimeBoard(
        Fc2Board(port=free_udp_port(), params=ParamStore(load_params_file(default_params_path("fc2"))))
    ) as rt:
        code = cli_check.run(
            _check_args(["--config", str(cfg), "--fc2", f"udpout:127.0.0.1:{rt.board.port}", "--timeout", "6"])
        )
    out = capsys.readouterr().out
    assert code == 1
    assert _row(out, "VT_ARSP_TRNS").split()[-1] == "UNKNOWN"


def test_navigating_comes_from_the_estimator_not_from_local_position_arriving(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with RealTimeBoard(
        Fc1Board(port=free_udp_port(), params=ParamStore(load_params_file(default_params_path("fc1"))))
    ) as rt:
        code, out = run_check(capsys, 1, f"udpout:127.0.0.1:{rt.board.port}")
    assert code == 0, out
    assert "EKF: NOT navigating" in out  # no mocap: LOCAL_POSITION_NED arrives, but it is not valid


def test_second_tool_on_the_port_gets_nothing_and_says_why(capsys: pytest.CaptureFixture[str]) -> None:
    import os

    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    board = Fc1Board(port=free_udp_port(), params=ParamStore(load_params_file(default_params_path("fc1"))))
    first = mavutil.mavlink_connection(f"udpout:127.0.0.1:{board.port}", source_system=1, source_component=191)
    try:
        first.mav.heartbeat_send(18, 8, 0, 0, 0)  # the daemon (or any tool) spoke first
        with RealTimeBoard(board) as rt:
            code, out = run_check(capsys, 1, f"udpout:127.0.0.1:{rt.board.port}")
            assert rt.board.partner is not None
            assert rt.board.rx_from_others > 0  # the check's requests arrived; the answers went to the partner
    finally:
        first.close()
    assert code == 1
    assert "PX4 answers only the first partner it heard from" in out


def test_check_refuses_while_the_daemon_holds_its_lock(capsys: pytest.CaptureFixture[str], tmp_path: object) -> None:
    state = f"{tmp_path}/state.json"
    cfg = tmp_path / "onboard.toml"  # type: ignore[operator]
    cfg.write_text(f'[fc1]\nurl = "udpout:127.0.0.1:9"\n[daemon]\nstate_file = "{state}"\n')
    lock = DaemonLock(state)
    assert lock.acquire()
    try:
        assert cli_check.run(_check_args(["--config", str(cfg)])) == 1
        assert "the daemon is running" in capsys.readouterr().err
    finally:
        lock.release()
