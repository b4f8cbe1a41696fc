"""zenoh's own security on the ground link, over REAL zenoh sessions on loopback (scouting off, explicit
``tls/127.0.0.1`` / ``tcp/127.0.0.1`` endpoints), with a CA and certificates the test makes (tests/pki.py).

Issue 14 "zenoh telemetry": any peer could read state, pose, health and events, and no TLS or
authentication was configured anywhere. Now, with ``[ground.tls]`` (mutual TLS) and zenoh access control
(``operators``/``observers``): a peer without a certificate of the rig's CA is not even connected; a peer
with one but not named is connected and denied everything; an observer reads and cannot command; an
operator reads and commands. ``[ground.usrpwd]``: a peer without the password is not connected."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from spero_onboard.config import load_config
from spero_onboard.core.states import FlightState
from spero_onboard.ground.config import GroundConfig, ZenohTls, ZenohUsrPwd, ground_from_toml, load_keys
from spero_onboard.ground.link import GroundClient, GroundLink
from spero_onboard.ground.protocol import GroundCommandKind, key, sign_command
from spero_onboard.ground.session import session_config
from tests.conftest import free_tcp_port
from tests.pki import Ca, Node, rig_examples

pytestmark = pytest.mark.integration

K = b"security-test-key-0123456789abcd"
KEYS = {"ground": K}
VEHICLE = "spero1"
WAIT_S = 10.0  # bound on any wait for something that must happen; the happy path takes milliseconds
TOPICS = ("state", "pose", "health", "events")


def wait_until(pred: Callable[[], bool], timeout_s: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@dataclass
class Rig:
    port: int
    ca: Ca
    vehicle_node: Node
    link: GroundLink

    @property
    def tls_endpoint(self) -> str:
        return f"tls/127.0.0.1:{self.port}"


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    ca = Ca(tmp_path / "pki", "spero-rig-ca")
    vehicle = ca.node("spero1-pi")
    port = free_tcp_port()
    cfg = GroundConfig(connect=(), listen=(f"tls/127.0.0.1:{port}",), tls=vehicle.tls(),
                       operators=("gcs-laptop",), observers=("viewer",))  # fmt: skip
    assert cfg.validate() == []
    with GroundLink(cfg, VEHICLE, KEYS) as link:
        yield Rig(port, ca, vehicle, link)


class Peer:
    """A raw zenoh session that subscribes to every telemetry topic and can put on the command key."""

    def __init__(self, conf: zenoh.Config) -> None:
        self.session = zenoh.open(conf)
        self.got: dict[str, int] = dict.fromkeys(TOPICS, 0)
        self._lock = threading.Lock()
        self._subs = [self.session.declare_subscriber(key(VEHICLE, t), self._on(t)) for t in TOPICS]

    def _on(self, topic: str) -> Callable[[zenoh.Sample], None]:
        def cb(_s: zenoh.Sample) -> None:
            with self._lock:
                self.got[topic] += 1

        return cb

    @property
    def connected(self) -> bool:
        return bool(list(self.session.info.peers_zid()))

    def put_command(self, payload: bytes) -> None:
        self.session.put(key(VEHICLE, "cmd"), payload, congestion_control=zenoh.CongestionControl.BLOCK)

    def close(self) -> None:
        self.session.close()  # type: ignore[no-untyped-call]


def tls_peer(endpoint: str, tls: ZenohTls | None, proto: str = "tls") -> Peer:
    ep = endpoint.replace("tls/", f"{proto}/")
    return Peer(session_config([ep], [], tls=tls))


def publish_until(link: GroundLink, done: Callable[[], bool]) -> None:
    """Publish every telemetry topic until ``done`` (bounded): so a negative is observed beside a positive."""
    deadline = time.monotonic() + WAIT_S
    t = 0.0
    while not done() and time.monotonic() < deadline:
        t += 0.1
        link.publish_state(FlightState.VTOL, "test", t)
        link.publish_pose((1.0, 2.0, -1.0), (1.0, 0.0, 0.0, 0.0), t)
        link.publish_health({"links": {"fc1": {"up": True}}}, t)
        link.publish_event("notice", "test", t)
        time.sleep(0.02)
    for _ in range(5):  # a few more after the positive: a denied peer had every chance
        link.publish_state(FlightState.VTOL, "test", t)
        link.publish_pose((1.0, 2.0, -1.0), (1.0, 0.0, 0.0, 0.0), t)
        link.publish_health({}, t)
        link.publish_event("notice", "test", t)


def signed_kill() -> bytes:
    return sign_command(K, GroundCommandKind.KILL, "ground", time.time_ns(), uuid.uuid4().hex)


def test_unauthenticated_peers_cannot_read_telemetry_nor_send_commands(rig: Rig, tmp_path: Path) -> None:
    rogue_ca = Ca(tmp_path / "rogue", "rogue-ca")
    operator = tls_peer(rig.tls_endpoint, rig.ca.node("gcs-laptop").tls())
    observer = tls_peer(rig.tls_endpoint, rig.ca.node("viewer").tls())
    outsiders = {
        "plain tcp to the TLS port": tls_peer(rig.tls_endpoint, None, proto="tcp"),
        "TLS without a client certificate": tls_peer(rig.tls_endpoint, ZenohTls(root_ca=str(rig.ca.path))),
        "the operator's name signed by another CA": tls_peer(
            rig.tls_endpoint, rogue_ca.node("gcs-laptop").tls(root_ca=rig.ca.path)
        ),
        "a rig certificate not named in operators/observers": tls_peer(rig.tls_endpoint, rig.ca.node("mocap-pc").tls()),
    }
    try:
        assert wait_until(lambda: operator.connected and observer.connected)
        assert rig.link.wait_matched("state", WAIT_S)
        for p in outsiders.values():
            p.put_command(signed_kill())  # signed with the right HMAC key: zenoh must stop it all the same
        operator.put_command(signed_kill())
        assert wait_until(lambda: rig.link.counters.kills >= 1)
        publish_until(rig.link, lambda: min(operator.got.values()) > 0 and min(observer.got.values()) > 0)
        assert min(operator.got.values()) > 0, operator.got
        assert min(observer.got.values()) > 0, observer.got
        for what, p in outsiders.items():
            assert p.got == dict.fromkeys(TOPICS, 0), f"{what} read telemetry: {p.got}"
        assert not outsiders["plain tcp to the TLS port"].connected
        assert not outsiders["TLS without a client certificate"].connected
        assert not outsiders["the operator's name signed by another CA"].connected
        assert outsiders["a rig certificate not named in operators/observers"].connected  # connected, denied
        assert rig.link.counters.received == 1  # only the operator's kill reached the link
        assert [c.kind for c in rig.link.poll_commands()] == [GroundCommandKind.KILL]
    finally:
        for p in (operator, observer, *outsiders.values()):
            p.close()


def test_an_observer_cannot_command(rig: Rig) -> None:
    observer = tls_peer(rig.tls_endpoint, rig.ca.node("viewer").tls())
    operator = tls_peer(rig.tls_endpoint, rig.ca.node("gcs-laptop").tls())
    try:
        assert wait_until(lambda: operator.connected and observer.connected)
        observer.put_command(signed_kill())
        operator.put_command(signed_kill())
        assert wait_until(lambda: rig.link.counters.received >= 1)
        assert rig.link.counters.received == 1
    finally:
        observer.close()
        operator.close()


def test_the_operator_tools_round_trip_over_mutual_tls(rig: Rig) -> None:
    """``ground send`` (GroundClient) over TLS with the operator's certificate: matched, answered."""
    cfg = GroundConfig(connect=(rig.tls_endpoint,), listen=(), tls=rig.ca.node("gcs-laptop").tls())
    out: list[object] = []

    def serve() -> None:
        assert rig.link.wait_commands(WAIT_S)
        for c in rig.link.poll_commands():
            rig.link.reply(c, True, "kill")

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    with GroundClient.from_config(cfg, VEHICLE) as client:
        out.append(client.send(GroundCommandKind.KILL, K, WAIT_S))
    t.join(WAIT_S)
    reply = out[0]
    assert reply is not None
    assert getattr(reply, "accepted", None) is True


def test_user_password_authentication(tmp_path: Path) -> None:
    port = free_tcp_port()
    dictionary = tmp_path / "users.txt"
    dictionary.write_text("gcs-laptop:correct horse battery\n")
    dictionary.chmod(0o600)
    good, bad = tmp_path / "good.pw", tmp_path / "bad.pw"
    good.write_text("correct horse battery\n")
    bad.write_text("wrong\n")
    for f in (good, bad):
        f.chmod(0o600)
    users = ZenohUsrPwd(dictionary_file=str(dictionary))
    cfg = GroundConfig(connect=(), listen=(f"tcp/127.0.0.1:{port}",), usrpwd=users, operators=("gcs-laptop",))
    assert cfg.validate() == []
    ep = f"tcp/127.0.0.1:{port}"
    with GroundLink(cfg, VEHICLE, KEYS) as link:
        nobody = Peer(session_config([ep], []))
        wrong = Peer(session_config([ep], [], usrpwd=ZenohUsrPwd(user="gcs-laptop", password_file=str(bad))))
        right = Peer(session_config([ep], [], usrpwd=ZenohUsrPwd(user="gcs-laptop", password_file=str(good))))
        try:
            assert wait_until(lambda: right.connected)
            for p in (nobody, wrong, right):
                p.put_command(signed_kill())
            assert wait_until(lambda: link.counters.received >= 1)
            publish_until(link, lambda: right.got["state"] > 0)
            assert not nobody.connected
            assert not wrong.connected
            assert nobody.got["state"] == wrong.got["state"] == 0
            assert link.counters.received == 1
        finally:
            for p in (nobody, wrong, right):
                p.close()


def test_the_documented_rig_set_up_works_and_the_defaults_are_closed(tmp_path: Path) -> None:
    """Issue 14 "defaults": the example ground config listened on 0.0.0.0 with scouting on. The rig example
    now listens on one address over mutual TLS with access control; with the files the rig set-up makes
    (docs/ground.md), the laptop example commands the vehicle and reads its telemetry."""
    onboard, laptop = rig_examples(tmp_path)
    cfg = load_config(onboard)
    g = cfg.ground
    assert g is not None
    assert g.scouting is False
    assert g.tls.enabled
    assert g.tls.mutual
    assert g.operators == ("gcs-laptop",)
    assert all(ep.startswith("tls/") and "0.0.0.0" not in ep and "[::]" not in ep for ep in g.listen + g.connect)
    port = free_tcp_port()
    loop = f"tls/127.0.0.1:{port}"  # the test's stand-in for the Pi's ground-network address
    g = dataclasses.replace(g, listen=(loop,))
    vehicle, op = ground_from_toml(laptop)
    op = dataclasses.replace(op, connect=(loop,))
    assert op.validate() == []
    out: list[object] = []
    with GroundLink(g, cfg.vehicle, load_keys(g)) as link:

        def serve() -> None:
            assert link.wait_commands(WAIT_S)
            for c in link.poll_commands():
                out.append(c)
                link.reply(c, True, "kill")

        t = threading.Thread(target=serve, daemon=True)
        t.start()
        with GroundClient.from_config(op, vehicle) as client:
            reply = client.send(GroundCommandKind.KILL, load_keys(op)["gcs-laptop"], WAIT_S, key_id="gcs-laptop")
            with client.telemetry(("state",)) as q:
                assert link.wait_matched("state", WAIT_S)
                link.publish_state(FlightState.KILL, "ground kill", 1.0)
                assert q.get(timeout=WAIT_S).body["state"] == "KILL"
        t.join(WAIT_S)
    assert reply is not None
    assert reply.accepted
    assert [getattr(c, "sender", None) for c in out] == ["gcs-laptop"]


DOCS = Path(__file__).resolve().parents[2] / "docs" / "ground.md"


def _rig_pki_block() -> str:
    text = DOCS.read_text()
    after = text.split("<!-- rig-pki", 1)[1]
    return after.split("```sh\n", 1)[1].split("```", 1)[0]


@pytest.mark.skipif(shutil.which("openssl") is None or shutil.which("bash") is None, reason="needs openssl and bash")
def test_the_documented_openssl_recipe_makes_files_that_work(tmp_path: Path) -> None:
    """docs/ground.md's rig set-up block, run as written (the Pi's address set to 127.0.0.1): the files it
    makes, named as the examples name them, give a working mutual-TLS link with access control."""
    script = _rig_pki_block().replace("ADDR=192.168.50.2", "ADDR=127.0.0.1")
    assert "ADDR=127.0.0.1" in script
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    pi, laptop = tmp_path / "pi", tmp_path / "laptop"
    port = free_tcp_port()
    ep = f"tls/127.0.0.1:{port}"
    vehicle_cfg = GroundConfig(connect=(), listen=(ep,), key_dir=str(pi / "ground-keys"), operators=("gcs-laptop",),
                               tls=ZenohTls(str(pi / "tls/ca.pem"), str(pi / "tls/spero1-pi.pem"),
                                            str(pi / "tls/spero1-pi.key")))  # fmt: skip
    laptop_cfg = GroundConfig(connect=(ep,), listen=(), key_file=str(laptop / "gcs-laptop.key"),
                              tls=ZenohTls(str(laptop / "tls/ca.pem"), str(laptop / "tls/gcs-laptop.pem"),
                                           str(laptop / "tls/gcs-laptop.key")))  # fmt: skip
    assert vehicle_cfg.validate() == []
    assert vehicle_cfg.tls.validate() == []
    assert laptop_cfg.validate() == []
    assert laptop_cfg.tls.validate() == []
    with GroundLink(vehicle_cfg, VEHICLE, load_keys(vehicle_cfg)) as link:
        out: list[object] = []

        def serve() -> None:
            assert link.wait_commands(WAIT_S)
            for c in link.poll_commands():
                out.append(c.sender)
                link.reply(c, True, "kill")

        t = threading.Thread(target=serve, daemon=True)
        t.start()
        with GroundClient.from_config(laptop_cfg, VEHICLE) as client:
            reply = client.send(
                GroundCommandKind.KILL, load_keys(laptop_cfg)["gcs-laptop"], WAIT_S, key_id="gcs-laptop"
            )
        t.join(WAIT_S)
    assert reply is not None
    assert reply.accepted
    assert out == ["gcs-laptop"]
