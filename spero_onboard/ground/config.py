"""``[ground]``: the zenoh ground link's endpoints, keys, zenoh security and limits (SPEC section 9,
docs/ground.md). Pure (files are only read by ``validate``/``load_keys``; nothing imports zenoh)."""

from __future__ import annotations

import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

from spero_onboard.ground.protocol import KEY_ID_RE

_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/.+")
_HOSTPORT_RE = re.compile(r"^(tcp|udp|tls|quic|ws)/(\[[0-9a-fA-F:]+\]|[^:/\[\]]+):(\d+)$")
_NAME_RE = re.compile(r"[A-Za-z0-9_.\-]{1,64}")  # a certificate common name or a zenoh user name

MIN_KEY_BYTES = 16
MAX_KEY_BYTES = 1024
MAX_KEYS = 64
KEY_SUFFIX = ".key"


@dataclass(frozen=True, slots=True)
class ZenohTls:
    """``[ground.tls]`` (and the mocap zenoh source's): zenoh's own TLS, mutual by default.

    ``root_ca`` is the certificate (PEM) of the rig's CA, which signed every node's certificate;
    ``certificate``/``private_key`` are this node's (PEM). With ``mutual`` (the default) a listener
    accepts only peers that present a certificate signed by ``root_ca``, and a connecting node presents
    its own. ``verify_name``: a connecting node checks that the listener's certificate names the address
    it connects to (its subjectAltName)."""

    root_ca: str = ""
    certificate: str = ""
    private_key: str = ""
    mutual: bool = True
    verify_name: bool = True

    @property
    def enabled(self) -> bool:
        return bool(self.root_ca or self.certificate or self.private_key)

    def validate(self) -> list[str]:
        """Problems named by field (the loader prefixes the table: ``ground.tls.root_ca: ...``)."""
        if not self.enabled:
            return []
        problems: list[str] = []
        files = (("root_ca", "CERTIFICATE"), ("certificate", "CERTIFICATE"), ("private_key", "PRIVATE KEY"))
        for name, marker in files:
            path = getattr(self, name)
            if not path:
                problems.append(f"{name}: missing; TLS needs root_ca, certificate and private_key (PEM files)")
                continue
            problems.extend(_pem_problem(name, path, marker, secret=name == "private_key"))
        return problems


@dataclass(frozen=True, slots=True)
class ZenohUsrPwd:
    """``[ground.usrpwd]``: zenoh's user-password authentication. ``user``/``password_file`` are this
    node's credentials (the file's first line is the password); ``dictionary_file`` (a listener's) holds the
    ``user:password`` lines it accepts."""

    user: str = ""
    password_file: str = ""
    dictionary_file: str = ""

    @property
    def enabled(self) -> bool:
        return bool(self.user or self.password_file or self.dictionary_file)

    def validate(self) -> list[str]:
        """Problems named by field (the loader prefixes the table: ``ground.usrpwd.user: ...``)."""
        problems: list[str] = []
        if bool(self.user) != bool(self.password_file):
            problems.append("user: give both user and password_file (or neither)")
        if self.user and not _NAME_RE.fullmatch(self.user):
            problems.append(f"user: {self.user!r} must be 1..64 of [A-Za-z0-9_.-]")
        for name in ("password_file", "dictionary_file"):
            path = getattr(self, name)
            if path:
                problems.extend(_secret_file_problem(name, Path(path)))
        if self.password_file and not problems and not read_password(self.password_file):
            problems.append(f"password_file: {self.password_file}: empty; the password is its first line")
        return problems


def read_password(path: str) -> str:
    """The first line of a password file (stripped); "" when unreadable."""
    try:
        return Path(path).expanduser().read_text(encoding="utf-8").splitlines()[0].strip()
    except (OSError, UnicodeDecodeError, IndexError):
        return ""


def _secret_file_problem(where: str, p: Path) -> list[str]:
    p = p.expanduser()
    try:
        st = p.stat()
    except OSError as exc:
        return [f"{where}: {p}: cannot read it: {exc.strerror or exc}"]
    if not stat.S_ISREG(st.st_mode):
        return [f"{where}: {p}: not a regular file"]
    if st.st_mode & 0o077:
        return [f"{where}: {p}: readable by others (mode {stat.S_IMODE(st.st_mode):o}); fix: chmod 600 {p}"]
    return []


def _pem_problem(where: str, path: str, marker: str, *, secret: bool) -> list[str]:
    p = Path(path).expanduser()
    if secret:
        found = _secret_file_problem(where, p)
        if found:
            return found
    try:
        head = p.read_bytes()[: 1 << 16]
    except OSError as exc:
        return [f"{where}: {p}: cannot read it: {exc.strerror or exc}"]
    if f"-----BEGIN {marker}-----".encode() not in head and not (
        marker == "PRIVATE KEY" and re.search(rb"-----BEGIN [A-Z ]*PRIVATE KEY-----", head)
    ):
        return [f"{where}: {p}: not a PEM {marker.lower()} (no '-----BEGIN {marker}-----' line)"]
    return []


@dataclass(frozen=True, slots=True)
class GroundConfig:
    """The ``[ground]`` table. Absent table = ground link off.

    ``scouting`` false (the default) turns zenoh's multicast and gossip scouting off: peers are found
    only through ``connect``/``listen``.

    Keys (HMAC-SHA256, one per sender): ``key_dir`` holds one ``<key id>.key`` file per sender (the
    vehicle's side: every operator's key); ``key_file`` is one key whose id is its file name without
    ``.key`` (an operator's side, or a vehicle with one sender). A command names its key id and is
    signed with that key; the sender IS the key id. 16..1024 bytes each (surrounding whitespace
    stripped), no two alike; on the vehicle they must not be readable by others (chmod 600). No key at
    all: every ground command is refused (telemetry still flows).

    Replay: a command's nonce (the sender's wall-clock ns) must be within ``replay_window_s`` of the
    vehicle's clock, newer than the daemon's start, and newer than the last accepted from that key, which
    is kept in ``replay_file`` (default: ``ground-replay.json`` beside ``[daemon] state_file``).

    Flood limits: at most ``command_rate_per_s`` commands per sender (bursts of ``command_burst``); a kill
    is never rate-limited.

    zenoh security (zenoh's own mechanisms, docs/ground.md "Rig set-up"): ``[ground.tls]`` (mutual TLS;
    every endpoint must then be ``tls/``), ``[ground.usrpwd]``, and zenoh access control: with
    ``operators`` and/or ``observers`` given, only those certificate common names (user names without TLS)
    may use the link, operators to command and read telemetry, observers to read it.
    """

    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    listen: tuple[str, ...] = ()
    scouting: bool = False
    key_file: str = ""
    key_dir: str = ""
    reply_timeout_s: float = 2.0
    replay_window_s: float = 10.0
    replay_file: str = ""
    vehicle: str = ""  # empty = the config's top-level ``vehicle``
    command_rate_per_s: float = 5.0
    command_burst: int = 10
    operators: tuple[str, ...] = ()
    observers: tuple[str, ...] = ()
    tls: ZenohTls = field(default_factory=ZenohTls)
    usrpwd: ZenohUsrPwd = field(default_factory=ZenohUsrPwd)

    def validate(self) -> list[str]:
        problems: list[str] = []
        for key, endpoints in (("connect", self.connect), ("listen", self.listen)):
            for ep in endpoints:
                if not _ENDPOINT_RE.match(ep):
                    problems.append(f"ground.{key}: {ep!r} is not a zenoh endpoint; expected e.g. 'tcp/127.0.0.1:7447'")
                    continue
                m = _HOSTPORT_RE.match(ep)
                if m is not None and not 0 < int(m.group(3)) < 65536:
                    problems.append(f"ground.{key}: {ep!r}: port must be 1..65535")
                if self.tls.enabled and not ep.startswith("tls/"):
                    problems.append(f"ground.{key}: {ep!r} with [ground.tls] set: use 'tls/HOST:PORT' "
                                    "(zenoh accepts only TLS links then)")  # fmt: skip
        if not self.connect and not self.listen and not self.scouting:
            problems.append("ground: with scouting off, give at least one `connect` or `listen` endpoint")
        if not 0 < self.reply_timeout_s <= 60:
            problems.append(f"ground.reply_timeout_s: must be in (0, 60] s, got {self.reply_timeout_s}")
        if not 0.5 <= self.replay_window_s <= 300:
            problems.append(f"ground.replay_window_s: must be in [0.5, 300] s (the clocks' agreement plus the "
                            f"link's delay), got {self.replay_window_s}")  # fmt: skip
        if not 0.1 <= self.command_rate_per_s <= 100:
            problems.append(f"ground.command_rate_per_s: must be in [0.1, 100], got {self.command_rate_per_s}")
        if not 1 <= self.command_burst <= 100:
            problems.append(f"ground.command_burst: must be in 1..100, got {self.command_burst}")
        if self.vehicle and not re.fullmatch(r"[A-Za-z0-9_\-]+", self.vehicle):
            problems.append(f"ground.vehicle: {self.vehicle!r} must be letters, digits, '_' or '-' (a zenoh key chunk)")
        if self.key_file or self.key_dir:
            try:
                load_keys(self)
            except ValueError as exc:
                problems.append(str(exc))
            else:
                problems.extend(check_key_permissions(self))
        for name, names in (("operators", self.operators), ("observers", self.observers)):
            for n in names:
                if not _NAME_RE.fullmatch(n):
                    problems.append(f"ground.{name}: {n!r} must be a certificate common name or user name "
                                    "(1..64 of [A-Za-z0-9_.-])")  # fmt: skip
        if (self.operators or self.observers) and not (self.tls.enabled or self.usrpwd.enabled):
            problems.append("ground.operators/observers: name certificate common names or user names, so they "
                            "need [ground.tls] or [ground.usrpwd]")  # fmt: skip
        return problems  # [ground.tls] and [ground.usrpwd] check themselves (the loader runs their validate)

    @property
    def access_control(self) -> bool:
        return bool(self.operators or self.observers)


def key_id_of(path: str | Path) -> str:
    """A key file's id: its name without ``.key``."""
    name = Path(path).name
    return name[: -len(KEY_SUFFIX)] if name.endswith(KEY_SUFFIX) else name


def load_key(path: str | Path) -> bytes:
    """One HMAC key from a file (whitespace stripped; ``~`` expanded). Raises ValueError naming the problem."""
    p = Path(path).expanduser()
    try:
        key = p.read_bytes()[: MAX_KEY_BYTES * 4].strip()
    except OSError as exc:
        raise ValueError(f"{p}: cannot read the key file: {exc.strerror or exc}") from exc
    if not MIN_KEY_BYTES <= len(key) <= MAX_KEY_BYTES:
        raise ValueError(f"{p}: key is {len(key)} bytes, need {MIN_KEY_BYTES}..{MAX_KEY_BYTES} "
                         "(make one: head -c 32 /dev/urandom | xxd -p -c 64)")  # fmt: skip
    return key


def load_keys(cfg: GroundConfig) -> dict[str, bytes]:
    """Every key of ``key_file`` and ``key_dir``, by key id. Raises ValueError naming the config key,
    the file and the fix. Files in ``key_dir`` not ending in ``.key`` are ignored."""
    files: list[tuple[str, Path]] = []
    if cfg.key_file:
        files.append(("ground.key_file", Path(cfg.key_file).expanduser()))
    if cfg.key_dir:
        d = Path(cfg.key_dir).expanduser()
        try:
            found = sorted(p for p in d.iterdir() if p.name.endswith(KEY_SUFFIX) and not p.name.startswith("."))
        except OSError as exc:
            raise ValueError(f"ground.key_dir: {d}: cannot list it: {exc.strerror or exc}") from exc
        if not found:
            raise ValueError(f"ground.key_dir: {d}: no <key id>{KEY_SUFFIX} file in it")
        if len(found) > MAX_KEYS:
            raise ValueError(f"ground.key_dir: {d}: {len(found)} keys, at most {MAX_KEYS}")
        files.extend(("ground.key_dir", p) for p in found)
    keys: dict[str, bytes] = {}
    for where, p in files:
        kid = key_id_of(p)
        if not KEY_ID_RE.fullmatch(kid):
            raise ValueError(f"{where}: {p}: the key id {kid!r} (the file name without .key) must be 1..32 of "
                             "[A-Za-z0-9_-]; rename the file")  # fmt: skip
        try:
            key = load_key(p)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from exc
        if kid in keys:
            raise ValueError(f"{where}: {p}: a second key with id {kid!r}")
        for other, other_key in keys.items():
            if other_key == key:
                raise ValueError(f"{where}: {p}: the same key as {other!r}; each sender needs its own key")
        keys[kid] = key
    return keys


def check_key_permissions(cfg: GroundConfig) -> list[str]:
    """The vehicle's key files must not be readable by others (``run`` and ``check-config`` check it)."""
    problems: list[str] = []
    if cfg.key_file:
        problems.extend(_secret_file_problem("ground.key_file", Path(cfg.key_file)))
    if cfg.key_dir:
        try:
            found = sorted(p for p in Path(cfg.key_dir).expanduser().iterdir() if p.name.endswith(KEY_SUFFIX))
        except OSError:
            return problems  # said by load_keys
        for p in found:
            problems.extend(_secret_file_problem("ground.key_dir", p))
    return problems


def ground_from_toml(path: str | Path) -> tuple[str, GroundConfig]:
    """``(vehicle, [ground])`` from a daemon config file, for the operator tools. Raises ConfigError.

    Only these keys are read (with the shared loader's rules), so the tools work with any daemon
    config; the full validation is ``spero-onboard check-config``."""
    import tomllib

    from spero_onboard.config.loader import parse_into
    from spero_onboard.errors import ConfigError

    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError([f"{p}: cannot read the config: {exc}"]) from exc
    vehicle = data.get("vehicle", "spero1")
    table = data.get("ground", {})
    problems: list[str] = []
    if not isinstance(vehicle, str):
        problems.append(f"vehicle: expected a string, got {vehicle!r}")
    if not isinstance(table, dict):
        problems.append("ground: expected a table")
        table = {}
    cfg = parse_into(GroundConfig, table, "ground", problems)
    if cfg is None or problems:
        raise ConfigError([f"{p}: {m}" for m in problems])
    return (cfg.vehicle or str(vehicle)), cfg
