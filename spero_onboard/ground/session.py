"""zenoh session configs built from the config's tables, with zenoh's own security (docs/ground.md).

``session_config`` is the one builder for every zenoh session of the project (the ground link, the
operator tools, the zenoh mocap source): peer mode, exactly the listed endpoints, scouting off unless
asked, a bound on the size of a received message, and, when configured:

- TLS (``ZenohTls``): ``transport/link/tls`` with the CA, this node's certificate and key, mutual TLS
  (``enable_mtls``: a listener refuses peers without a certificate signed by the CA, a connecting node
  presents its own), and ``transport/link/protocols = ["tls"]`` so no other kind of link is opened or
  accepted;
- user-password authentication (``ZenohUsrPwd``): ``transport/auth/usrpwd``;
- access control (``acl``, from ``vehicle_acl``): zenoh's ``access_control`` with ``default_permission``
  deny, subjects matched by certificate common name (TLS) or user name.

Nothing here invents a scheme: these are zenoh's configuration keys (eclipse-zenoh 1.x).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

import zenoh

from spero_onboard.ground.config import GroundConfig, ZenohTls, ZenohUsrPwd, read_password
from spero_onboard.ground.protocol import key

MAX_MESSAGE_BYTES = 1 << 16  # zenoh's defragmentation bound: a larger message is dropped by zenoh itself
TELEMETRY_KEYS = ("state", "pose", "health", "events", "cmd/reply")


def session_config(
    connect: Sequence[str],
    listen: Sequence[str],
    scouting: bool = False,
    *,
    tls: ZenohTls | None = None,
    usrpwd: ZenohUsrPwd | None = None,
    acl: dict[str, Any] | None = None,
    max_message_bytes: int = MAX_MESSAGE_BYTES,
) -> zenoh.Config:
    """A peer-mode zenoh config with exactly these endpoints and zenoh's own security as configured.

    ``scouting`` false turns multicast and gossip scouting off, so nothing is discovered or sent beyond
    the listed endpoints."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(scouting))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(scouting))
    conf.insert_json5("transport/link/rx/max_message_size", json.dumps(max_message_bytes))
    if tls is not None and tls.enabled:
        conf.insert_json5("transport/link/protocols", '["tls"]')
        conf.insert_json5(
            "transport/link/tls",
            json.dumps(
                {
                    "root_ca_certificate": tls.root_ca,
                    "listen_certificate": tls.certificate,
                    "listen_private_key": tls.private_key,
                    "connect_certificate": tls.certificate,
                    "connect_private_key": tls.private_key,
                    "enable_mtls": tls.mutual,
                    "verify_name_on_connect": tls.verify_name,
                }
            ),
        )
    if usrpwd is not None and usrpwd.enabled:
        auth: dict[str, str] = {}
        if usrpwd.user:
            auth["user"] = usrpwd.user
            auth["password"] = read_password(usrpwd.password_file)
        if usrpwd.dictionary_file:
            auth["dictionary_file"] = _path(usrpwd.dictionary_file)
        conf.insert_json5("transport/auth/usrpwd", json.dumps(auth))
    if acl is not None:
        conf.insert_json5("access_control", json.dumps(acl))
    return conf


def _path(p: str) -> str:
    return os.path.expanduser(p) if p else p


def ground_session_config(cfg: GroundConfig, vehicle: str | None = None) -> zenoh.Config:
    """The ground link's session (vehicle side when ``vehicle`` is given: with its access control), or an
    operator tool's (``vehicle`` None: no access control of its own)."""
    acl = vehicle_acl(cfg, vehicle) if vehicle is not None and cfg.access_control else None
    return session_config(cfg.connect, cfg.listen, cfg.scouting, tls=cfg.tls, usrpwd=cfg.usrpwd, acl=acl)


def vehicle_acl(cfg: GroundConfig, vehicle: str) -> dict[str, Any]:
    """zenoh access control for the vehicle's session: everything denied but, for ``operators``, putting
    commands on ``spero/<vehicle>/cmd`` and seeing the vehicle's subscriber there (``ground send`` waits for
    it), and for operators and observers, subscribing to and receiving the telemetry and replies."""
    field = "cert_common_names" if cfg.tls.enabled else "usernames"
    telemetry = [key(vehicle, t) for t in TELEMETRY_KEYS]
    rules = [
        {"id": "commands-in", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": [key(vehicle, "cmd")]},
        {"id": "command-subscriber-out", "permission": "allow", "flows": ["egress"],
         "messages": ["declare_subscriber"], "key_exprs": [key(vehicle, "cmd")]},
        {"id": "telemetry-subscribers-in", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber"], "key_exprs": telemetry},
        {"id": "telemetry-out", "permission": "allow", "flows": ["egress"], "messages": ["put"],
         "key_exprs": telemetry},
    ]  # fmt: skip
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    if cfg.operators:
        subjects.append({"id": "operators", field: list(cfg.operators)})
        policies.append({"rules": [r["id"] for r in rules], "subjects": ["operators"]})
    if cfg.observers:
        subjects.append({"id": "observers", field: list(cfg.observers)})
        policies.append({"rules": ["telemetry-subscribers-in", "telemetry-out"], "subjects": ["observers"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}
