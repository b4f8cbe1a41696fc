"""``attach_logs`` hooks a run's logs into the daemon: the links' FrameLog, the core's recorder, a new run
directory per start under ``[daemon] log_dir``, the header taken from the config file and state file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from spero_onboard import __version__
from spero_onboard.app.daemon import Daemon
from spero_onboard.app.state_file import StateFile
from spero_onboard.config import config_hash, load_config
from spero_onboard.core.states import FlightState
from spero_onboard.logs import attach_logs
from spero_onboard.logs.files import LogLimits, new_run_dir
from spero_onboard.logs.rawlog import read_segment, segments
from spero_onboard.provenance import git_commit
from tests.unit.test_logs_support import record_session, write_config

pytestmark = pytest.mark.unit


def test_attach_logs_hooks_the_daemon_and_records_the_run_header(tmp_path: Path) -> None:
    cfg_path = write_config(tmp_path)
    cfg = load_config(cfg_path)
    StateFile(cfg.daemon.state_file).write(FlightState.VTOL, 12.5, "old")
    runs = []
    starts = []
    for _ in range(2):  # two starts: two run directories
        daemon = Daemon(cfg, config_hash=config_hash(cfg_path))
        with attach_logs(daemon, cfg_path) as logs:
            assert daemon.frame_log is logs.tlog
            assert daemon.core.recorder is logs
            assert logs.run_dir.parent == Path(cfg.daemon.log_dir)
            runs.append(logs.run_dir)
            starts.append(daemon.core.start_ns)
    assert [p.name[:4] for p in runs] == ["0001", "0002"]
    header = read_segment(segments(runs[0])[0]).header
    assert header["config_text"] == cfg_path.read_text()
    assert header["config_hash"] == config_hash(cfg_path)
    assert header["state_file_text"] == Path(cfg.daemon.state_file).read_text()
    assert header["fc1_params_text"] == cfg.px4.param_file(1).read_text()
    assert header["start_ns"] == starts[0]
    assert header["ground"] is False
    # where the run came from (issue 15): the package version, this checkout's commit, the config hash
    assert header["software_version"] == __version__
    assert header["git_commit"] == git_commit()
    assert header["git_commit"] is not None  # the tests run from a checkout
    assert (runs[0] / "flight-000.tlog").exists()
    events = [json.loads(x) for x in (runs[0] / "events-000.jsonl").read_text().splitlines()]
    assert events[0]["kind"] == "head"
    assert (events[0]["software_version"], events[0]["git_commit"], events[0]["config_hash"]) == (
        __version__,
        git_commit(),
        config_hash(cfg_path),
    )
    assert "starting" in events[1]["text"]  # said while the core was built, before the logs opened


def test_the_disk_cap_holds_across_all_three_logs_and_older_runs_go_first(tmp_path: Path) -> None:
    limits = LogLimits(max_file_bytes=16_384, max_total_bytes=6 * 16_384)
    older = new_run_dir(tmp_path / "logs", "older")
    (older / "flight-000.tlog").write_bytes(bytes(20_000))
    s = record_session(tmp_path, limits=limits)
    total = sum(p.stat().st_size for p in (tmp_path / "logs").rglob("*") if p.is_file())
    assert total <= limits.max_total_bytes
    assert not older.exists()
    assert s.logs.deleted  # this run's own oldest segments went too
    assert all(p.stat().st_size <= limits.max_file_bytes for p in s.run_dir.iterdir())
    assert segments(s.run_dir)[-1].name != "inputs-000.sprl"
    assert (s.run_dir / "events-000.jsonl").exists()  # the open event log (never rotated here) is kept


def test_dry_run_actuator_values_go_to_the_events_log_not_the_raw_log(tmp_path: Path) -> None:
    cfg_path = write_config(tmp_path)
    cfg = load_config(cfg_path)
    daemon = Daemon(cfg, config_hash=config_hash(cfg_path), dry_run=True)
    with attach_logs(daemon, cfg_path) as logs:
        logs.record("dry_run_actuators", 123_000_000, (0.5, -1.0, -1.0, 1.0, 1.0, math.nan))
        run_dir = logs.run_dir
        unknown = logs.raw.counters.unknown_kinds
    lines = [json.loads(x) for x in (run_dir / "events-000.jsonl").read_text().splitlines()]
    (dry,) = [x for x in lines if x["kind"] == "dry_run_actuators"]
    assert dry["t_ns"] == 123_000_000
    assert dry["values"] == [0.5, -1.0, -1.0, 1.0, 1.0, None]
    assert unknown == 0  # not an input: the raw log skips it on purpose
