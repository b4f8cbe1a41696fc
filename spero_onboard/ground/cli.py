"""``spero-onboard ground watch``: the operator's live view of state and health over zenoh.

On a terminal: one refreshing table (rich) with the state, both FC links, the mocap rate and rejections, the
preflight go/no-go and its failures, the loop timing, the ground link's own counters and the latest events.
When stdout is not a terminal (a pipe, a log file, ``--plain``): one plain line per update instead."""

from __future__ import annotations

import argparse
import dataclasses
import queue
import sys
import time
from collections import deque
from typing import Any

from rich.console import Console, Group, RenderableType
from rich.live import Live
from rich.table import Table
from rich.text import Text

from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.ground.config import GroundConfig, ground_from_toml
from spero_onboard.ground.link import GroundClient, Telemetry

EXIT_NO_DATA = 2
REFRESH_HZ = 4.0
EVENTS_SHOWN = 6


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="operator config (TOML): vehicle, [ground] endpoints and TLS files")
    parser.add_argument("--connect", action="append", help="zenoh endpoint, e.g. tls/10.42.0.2:7447 (repeatable)")
    parser.add_argument("--listen", action="append", help="zenoh endpoint to listen on (repeatable)")
    parser.add_argument("--vehicle", help="key space spero/<vehicle>/... (default spero1 or the config's)")
    parser.add_argument("--count", type=int, help="exit after N messages")
    parser.add_argument("--timeout", type=float, help="exit 2 if no message arrives for this many seconds")
    parser.add_argument("--all", action="store_true", help="also show pose (plain lines: and every event)")
    parser.add_argument("--plain", action="store_true", help="plain lines even on a terminal")


def resolve(args: argparse.Namespace) -> tuple[str, GroundConfig]:
    """Config file first, then command-line overrides."""
    vehicle, cfg = ground_from_toml(args.config) if args.config else ("spero1", GroundConfig())
    connect = tuple(args.connect) if args.connect else cfg.connect
    listen = tuple(args.listen) if args.listen else cfg.listen
    if args.connect and not args.listen:
        listen = ()
    cfg = dataclasses.replace(cfg, connect=connect, listen=listen)
    problems = cfg.validate()
    if problems:
        raise ConfigError(problems)
    return (args.vehicle or vehicle), cfg


# ---- plain lines ----------------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    if isinstance(value, dict):
        return "{" + " ".join(f"{k}={_fmt(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ",".join(_fmt(v) for v in value) + "]"
    return str(value)


def _num(value: Any, spec: str = ".1f", none: str = "?") -> str:
    return format(value, spec) if isinstance(value, int | float) and not isinstance(value, bool) else none


def health_summary(b: dict[str, Any]) -> str:
    """The health record in one readable line (the plain mode's health line)."""
    parts = [f"state={b.get('state', '?')}"]
    links = b.get("links")
    if isinstance(links, dict):
        parts.append("links " + " ".join(f"{n}={_link_word(v)}" for n, v in links.items()))
    mocap = b.get("mocap")
    if isinstance(mocap, dict):
        parts.append(f"mocap {_num(mocap.get('rate_hz'))} Hz rejected {_rejections(mocap.get('counters'))}")
    elif "mocap_healthy" in b:
        parts.append(f"mocap {'ok' if b['mocap_healthy'] else 'UNHEALTHY'}")
    pre = b.get("preflight")
    if isinstance(pre, dict):
        failures = pre.get("failures")
        listed = "; ".join(map(str, failures)) if isinstance(failures, list) else ""
        parts.append("preflight GO" if pre.get("ok") else f"preflight NO-GO ({listed})")
    loop = b.get("loop")
    if isinstance(loop, dict):
        parts.append(f"loop overruns={loop.get('overruns', '?')} late={loop.get('late_ticks', '?')}")
    ground = b.get("ground")
    if isinstance(ground, dict):
        parts.append(f"ground refused={ground.get('refused', '?')} kills={ground.get('kills', '?')}")
    parts.append(f"version={b.get('version', b.get('software_version', '?'))}")
    return " | ".join(parts)


def _link_word(v: Any) -> str:
    if isinstance(v, dict):
        word = "up" if v.get("up") else "LOST"
        return word + (",armed" if v.get("armed") else "")
    return str(v)


def _rejections(counters: Any) -> int:
    if not isinstance(counters, dict):
        return 0
    return sum(v for k, v in counters.items() if isinstance(v, int) and k not in ("accepted", "received", "total"))


def format_line(msg: Telemetry) -> str:
    """One line per update: ``state`` as name(number) and reason, ``health`` summarised, the rest key=value."""
    b = msg.body
    t = b.get("t_s")
    head = f"t={t:.2f}" if isinstance(t, int | float) else "t=?"
    if msg.topic == "state":
        return f"{head} state {b.get('state')}({b.get('state_num')}) {b.get('reason', '')}".rstrip()
    if msg.topic == "health":
        return f"{head} health {health_summary(b)}"
    if msg.topic == "events":
        return f"{head} {b.get('severity', '?')}: {b.get('text', '')}"
    rest = " ".join(f"{k}={_fmt(v)}" for k, v in b.items() if k not in ("schema", "t_s"))
    return f"{head} {msg.topic} {rest}"


# ---- the live table -------------------------------------------------------------------------------


@dataclasses.dataclass
class WatchView:
    """The latest of every topic, folded from the telemetry stream; ``render()`` is the live table."""

    vehicle: str
    state: dict[str, Any] = dataclasses.field(default_factory=dict)
    health: dict[str, Any] = dataclasses.field(default_factory=dict)
    pose: dict[str, Any] = dataclasses.field(default_factory=dict)
    events: deque[dict[str, Any]] = dataclasses.field(default_factory=lambda: deque(maxlen=EVENTS_SHOWN))
    messages: int = 0
    last_wall_s: float | None = None

    def update(self, msg: Telemetry, wall_s: float) -> None:
        self.messages += 1
        self.last_wall_s = wall_s
        if msg.topic == "state":
            self.state = msg.body
        elif msg.topic == "health":
            self.health = msg.body
        elif msg.topic == "pose":
            self.pose = msg.body
        elif msg.topic == "events":
            self.events.append(msg.body)

    def render(self, wall_s: float) -> RenderableType:
        h = self.health
        table = Table(title=f"spero/{self.vehicle}", show_header=False, expand=False, padding=(0, 1))
        table.add_column("what", style="bold")
        table.add_column("value")
        state = self.state.get("state") or h.get("state") or "?"
        style = "bold red" if state == "KILL" else "bold green" if state not in ("?", "DISARMED") else "bold"
        table.add_row("state", Text(f"{state} ", style=style) + Text(str(self.state.get("reason", "")), style="dim"))
        age = "no data yet" if self.last_wall_s is None else f"{wall_s - self.last_wall_s:.1f} s ago"
        table.add_row("last update", f"t={_num(self.state.get('t_s', h.get('t_s')), '.2f')} s ({age})")
        for name, link in _dict(h, "links").items():
            if isinstance(link, dict):
                up = Text("up", style="green") if link.get("up") else Text("LOST", style="bold red")
                table.add_row(
                    f"link {name}",
                    up
                    + Text(
                        f"  armed={link.get('armed')}  reboots={link.get('reboots')}"
                        f"  command failures={link.get('command_failures')}"
                    ),
                )
        mocap = _dict(h, "mocap")
        if mocap:
            ok = Text("ok", style="green") if mocap.get("healthy") else Text("UNHEALTHY", style="bold red")
            rejected = ", ".join(
                f"{k} {v}" for k, v in _dict(mocap, "counters").items() if v and k not in ("accepted", "received")
            )
            rate, age_s = _num(mocap.get("rate_hz")), _num(mocap.get("age_s"), ".2f")
            table.add_row("mocap", ok + Text(f"  {rate} Hz  age {age_s} s  rejected: {rejected or 'none'}"))
        elif "mocap_healthy" in h:
            table.add_row("mocap", Text("ok", style="green") if h["mocap_healthy"] else Text("UNHEALTHY", style="red"))
        pre = _dict(h, "preflight")
        if pre:
            found = pre.get("failures")
            failures: list[Any] = found if isinstance(found, list) else []
            verdict = Text("GO", style="bold green") if pre.get("ok") else Text("NO-GO", style="bold red")
            table.add_row("preflight", verdict + Text("".join(f"\n  {f}" for f in failures)))
        loop = _dict(h, "loop")
        if loop:
            frac = _num(loop.get("recent_overrun_fraction"), ".1%")
            table.add_row(
                "loop",
                f"ticks {loop.get('ticks')}  overruns {loop.get('overruns')}  "
                f"late {loop.get('late_ticks')}  recent overrun {frac}",
            )
        ground = _dict(h, "ground")
        if ground:
            store = _dict(ground, "replay_store")
            store_txt = "" if store.get("ok", True) else f"  replay store: {store.get('error')}"
            counts = "  ".join(
                f"{k.replace('_', ' ')} {ground.get(k)}" for k in ("received", "refused", "rate_limited", "kills")
            )
            table.add_row("ground link", counts + store_txt)
        pos = self.pose.get("pos_ned_m")
        if isinstance(pos, list):
            table.add_row("position NED", " ".join(_num(v, "+.2f") for v in pos) + " m")
        version = h.get("version", h.get("software_version", "?"))
        table.add_row("version", f"{version}  config {str(h.get('config_hash', ''))[:12]}")
        if not self.events:
            return table
        events = Table(title="events", show_header=False, expand=False, padding=(0, 1))
        events.add_column("t")
        events.add_column("text")
        for ev in self.events:
            sev = str(ev.get("severity", ""))
            events.add_row(
                _num(ev.get("t_s"), ".2f"), Text(f"{sev}: {ev.get('text', '')}", style=_SEVERITY.get(sev, ""))
            )
        return Group(table, events)


_SEVERITY = {"critical": "red", "alert": "red", "emergency": "red", "error": "red", "warning": "yellow"}


def _dict(d: dict[str, Any], key: str) -> dict[str, Any]:
    v = d.get(key)
    return v if isinstance(v, dict) else {}


def run(args: argparse.Namespace, console: Console | None = None) -> int:
    """``console`` (tests): where the live table goes; default stdout, live only when it is a terminal."""
    try:
        vehicle, cfg = resolve(args)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return EXIT_NO_DATA
    console = console or Console()
    live = console.is_terminal and not args.plain
    topics = ("state", "health", "pose", "events") if (args.all or live) else ("state", "health", "events")
    try:
        with GroundClient.from_config(cfg, vehicle) as client, client.telemetry(topics) as q:
            print(f"watching spero/{vehicle}/ via {', '.join(cfg.connect or cfg.listen)}", file=sys.stderr)
            if live:
                return _live(args, console, vehicle, q)
            return _plain(args, q)
    except LinkError as exc:
        print(exc, file=sys.stderr)
        return EXIT_NO_DATA
    except KeyboardInterrupt:
        return 0


def _plain(args: argparse.Namespace, q: queue.SimpleQueue[Telemetry]) -> int:
    seen = 0
    while args.count is None or seen < args.count:
        try:
            msg = q.get(timeout=args.timeout)
        except queue.Empty:
            print(f"no telemetry for {args.timeout} s", file=sys.stderr)
            return EXIT_NO_DATA
        if msg.topic == "pose" and not args.all:
            continue
        print(format_line(msg), flush=True)
        seen += 1
    return 0


def _live(args: argparse.Namespace, console: Console, vehicle: str, q: queue.SimpleQueue[Telemetry]) -> int:
    view = WatchView(vehicle)
    silent_since = time.monotonic()
    with Live(view.render(time.monotonic()), console=console, refresh_per_second=REFRESH_HZ, transient=False) as lv:
        while args.count is None or view.messages < args.count:
            try:
                msg = q.get(timeout=1.0 / REFRESH_HZ)
            except queue.Empty:
                now = time.monotonic()
                lv.update(view.render(now))
                if args.timeout is not None and now - silent_since > args.timeout:
                    console.print(f"no telemetry for {args.timeout} s")
                    return EXIT_NO_DATA
                continue
            now = time.monotonic()
            silent_since = now
            view.update(msg, now)
            lv.update(view.render(now))
    return 0
