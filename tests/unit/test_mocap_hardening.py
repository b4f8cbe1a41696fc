"""Issue 14's mocap rows: the zenoh mocap decoder raises only ZenohPayloadError for the payloads that crashed it
(a 5,000-digit integer, deep nesting, non-ASCII, 1e42), an impossible pose is never forwarded, the defaults bind
loopback only, and ``mocap.source_host`` drops every other sender at the edge (counted)."""

from __future__ import annotations

import select
import socket
import tomllib
from pathlib import Path

import pytest

from spero_onboard.config import parse_config
from spero_onboard.errors import ConfigError
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.zenoh_source import ZenohPayloadError, decode_payload
from spero_onboard.relay.relay import MocapRelay
from tests.pki import rig_examples
from tests.unit.standins import vicon_datagram

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
POSE = b'"pos_m": [1.0, 2.0, 0.5], "q_wxyz": [1, 0, 0, 0]'


@pytest.mark.parametrize(
    "payload",
    [
        b'{"body": "SPERO", "frame": ' + b"7" * 5000 + b", " + POSE + b"}",  # ValueError (int digit limit)
        b"[" * 5000 + b"]" * 5000,  # RecursionError
        b'{"body": "SPERO", "frame": 1, "pos_m": [1e42, 0, 0], "q_wxyz": [1, 0, 0, 0]}',  # beyond float32
        b'{"body": "SPERO", "frame": 1, "pos_m": [' + b"9" * 400 + b", 0, 0], " + b'"q_wxyz": [1, 0, 0, 0]}',
        b'{"body": "SPERO", "frame": 1, "pos_m": [NaN, 0, 0], "q_wxyz": [1, 0, 0, 0]}',
        '{"body": "SPÉRO", "frame": -1, "pos_m": [1, 2, 3], "q_wxyz": [1, 0, 0, 0]}'.encode(),
        b'{"body": "SPERO", "frame": true, ' + POSE + b"}",
        b'{"body": "SPERO", "frame": 1, "occluded": "no", ' + POSE + b"}",
        b"\xff\xfe{}",
        b" " * 70_000,  # over the size limit: refused unread
    ],
)
def test_zenoh_payloads_that_crashed_the_decoder_raise_its_own_error(payload: bytes) -> None:
    with pytest.raises(ZenohPayloadError):
        decode_payload(payload, 0)


def test_an_impossible_vicon_pose_is_rejected_as_outside_the_room() -> None:
    cfg = MocapConfig(body="SPERO", rotor_body="", wing_body="")
    from spero_onboard.mocap.vicon import ViconDecoder

    dec, relay = ViconDecoder(cfg), MocapRelay(cfg)
    t = 1_000_000_000
    assert relay.ingest(dec.decode(vicon_datagram(1, (1.0, 0.3, 1.0)), t), t)
    out = []
    for k in range(20):  # agreeing with each other: the old relay accepted them as a jump
        t += 10_000_000
        out += relay.ingest(dec.decode(vicon_datagram(2 + k, (1e39, 1e39, 1e39)), t), t)
    assert out == []
    assert relay.health(t).counters["out_of_room"] == 20


def test_the_defaults_bind_loopback_and_the_rig_example_names_its_mocap_host(tmp_path: Path) -> None:
    cfg = MocapConfig(body="SPERO")
    assert cfg.listen.startswith("127.0.0.1:")
    assert cfg.natnet_local == "127.0.0.1"
    rig = tomllib.loads((ROOT / "examples" / "onboard.toml").read_text())["mocap"]
    assert rig["source_host"], "the rig example accepts mocap from its Vicon PC only"
    example = rig_examples(tmp_path)[0]  # with the rig's TLS and key files made (docs/ground.md)
    parsed = parse_config(tomllib.loads(example.read_text()), "onboard.toml")
    assert parsed.mocap.source_host == rig["source_host"]


@pytest.mark.parametrize("bad", ["0.0.0.0", "239.255.42.99", "vicon-pc", "255.255.255.255"])
def test_source_host_must_be_one_hosts_address(bad: str) -> None:
    with pytest.raises(ConfigError, match=r"mocap\.source_host"):
        parse_config({"mocap": {"body": "SPERO", "source_host": bad}, "fc1": {"url": "udpout:127.0.0.1:1"},
                      "fc2": {"url": "udpout:127.0.0.1:2", "system_id": 2}}, "t")  # fmt: skip


def test_source_host_drops_every_other_sender_at_the_edge() -> None:
    from spero_onboard.mocap.vicon import ViconSource

    for host, accepted in (("127.0.0.2", False), ("127.0.0.1", True)):
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx.bind(("127.0.0.1", 0))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:  # sends from 127.0.0.1
            src = ViconSource(MocapConfig(body="SPERO", source_host=host), sock=rx)
            tx.sendto(vicon_datagram(1, (1.0, 2.0, 3.0)), rx.getsockname())
            assert select.select([rx], [], [], 5.0)[0]
            got = src.read(8)
            assert [len(got), src.counters()["foreign"]] == ([1, 0] if accepted else [0, 1])
            src.close()


@pytest.mark.parametrize(
    ("key", "value"),
    [("lever_arm_frd_m", [1e308, 0.0, 0.0]), ("rate_hz", float("nan")), ("room_min_m", [0.0, 0.0, 200.0]),
     ("natnet_max_error_m", float("inf")), ("origin_lla", [0.0, 0.0, 1e308]), ("max_speed_m_s", 1e9),
     ("agree_angle_rad", 7.0), ("covariance_pos_m2", float("inf")), ("natnet_local", "0.0.0.0.0"),
     ("natnet_multicast", "10.0.0.1"), ("reacquire_samples", 10**6), ("source_rate_hz", float("inf"))],
)  # fmt: skip
def test_every_mocap_key_is_range_checked_with_its_name(key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=rf"mocap\.{key}"):
        parse_config({"mocap": {"body": "SPERO", key: value}, "fc1": {"url": "udpout:127.0.0.1:1"},
                      "fc2": {"url": "udpout:127.0.0.1:2", "system_id": 2}}, "t")  # fmt: skip


def test_the_zenoh_mocap_session_listens_only_where_told_and_takes_zenohs_tls(tmp_path: Path) -> None:
    """The mocap zenoh session is built by the ground link's builder: no default listener on every interface
    (zenoh's peer default is tcp/[::]:0), scouting off, and zenoh's own TLS when [mocap.zenoh_tls] is given."""
    import json

    from spero_onboard.mocap.zenoh_source import zenoh_config
    from tests.pki import Ca

    plain = zenoh_config(MocapConfig(body="SPERO", source="zenoh", zenoh_connect=("tcp/127.0.0.1:7448",)))
    assert json.loads(plain.get_json("listen/endpoints")) == []
    assert json.loads(plain.get_json("scouting/multicast/enabled")) is False
    tls = Ca(tmp_path, "spero-test-ca").node("spero1-pi").tls()
    secure = zenoh_config(MocapConfig(body="SPERO", source="zenoh", zenoh_connect=("tls/127.0.0.1:7448",),
                                      zenoh_tls=tls))  # fmt: skip
    assert json.loads(secure.get_json("transport/link/protocols")) == ["tls"]
