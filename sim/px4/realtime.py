"""Both emulated boards and a plant on the wall clock, so outside tools (MAVProxy, QGroundControl, MAVSDK)
can connect: ``python -m sim.px4.realtime --fc1-port 14561 --fc2-port 14562``.

This is an edge: it reads the machine's monotonic clock and sleeps between ticks. Without the daemon there
is nobody to relay mocap, so by default the boards' EKFs are fed the plant's pose directly at 50 Hz (as a
perfect relay would) and each gets the global origin after its first fused sample, so the boards navigate
and can arm. Connect a GCS with e.g. ``mavproxy.py --master=udpout:127.0.0.1:14562`` (the boards answer the
last sender, like PX4's udp "-u" port) or MAVSDK ``udpout://127.0.0.1:14562``.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections.abc import Sequence

from sim.interfaces import PlantTruth
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.inputs import merge_inputs
from sim.px4.params import ParamStore, default_params_path, load_params_file

DEFAULT_ORIGIN_LLA = (42.3601, -71.0942, 10.0)


class RealtimeSim:
    """Boards + plant stepped together at ``rate_hz``; ``tick(now_s)`` is one step (time passed in), ``run``
    paces it on the wall clock."""

    def __init__(
        self,
        fc1_port: int,
        fc2_port: int,
        *,
        rate_hz: float = 100.0,
        feed_vision: bool = True,
        plant: str = "spero",
        origin_lla: tuple[float, float, float] = DEFAULT_ORIGIN_LLA,
    ) -> None:
        self.fc1 = Fc1Board(port=fc1_port, params=ParamStore(load_params_file(default_params_path("fc1"))))
        self.fc2 = Fc2Board(port=fc2_port, params=ParamStore(load_params_file(default_params_path("fc2"))))
        self.dt_s = 1.0 / rate_hz
        self.feed_vision = feed_vision
        self.origin_lla = origin_lla
        self._n = 0
        self.rc_us = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1000]
        if plant == "spero":
            from sim.plant import Plant

            self._plant: Plant | None = Plant()
            self._quad = None
        elif plant == "quad":
            from sim.px4.quad_plant import QuadPlant

            self._plant = None
            self._quad = QuadPlant()
        else:
            raise ValueError(f"realtime: unknown plant {plant!r} (use 'spero' or 'quad')")
        self.fc1.set_rc(self.rc_us)
        self.fc2.set_rc(self.rc_us)

    def close(self) -> None:
        self.fc1.close()
        self.fc2.close()

    def truth(self) -> PlantTruth:
        if self._plant is not None:
            return self._plant.truth()
        assert self._quad is not None
        return self._quad.truth()

    def tick(self, now_s: float) -> None:
        tr = self.truth()
        for b in (self.fc1, self.fc2):
            b.receive(now_s)
            if self.feed_vision and self._n % 2 == 0:
                b.ekf.on_vision(
                    now_s, now_s, pos_ned_m=tr.pos_ned_m, q_wxyz=tr.q_frd_to_ned_wxyz, frame_id=1, reset_counter=0
                )
                if b.ekf.navigating and not b.ekf.origin_set:  # as the daemon does: once the EKF fuses
                    b.ekf.set_origin(*self.origin_lla)
            b.step(now_s, tr)
        self._n += 1
        u = merge_inputs(self.fc1.outputs(), self.fc2.outputs(), 0.0)
        if self._plant is not None:
            steps = 5
            for _ in range(steps):
                self._plant.step(u, self.dt_s / steps)
        else:
            assert self._quad is not None
            self._quad.advance(now_s + self.dt_s, u.quad_throttle)

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        t0 = time.monotonic()
        k = 0
        while duration_s is None or k * self.dt_s < duration_s:
            if stop is not None and stop.is_set():
                return
            self.tick(k * self.dt_s)
            k += 1
            delay = t0 + k * self.dt_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)  # real-time pacing (this module is the wall-clock edge)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.px4.realtime", description=__doc__)
    ap.add_argument("--fc1-port", type=int, default=14561)
    ap.add_argument("--fc2-port", type=int, default=14562)
    ap.add_argument("--plant", choices=("spero", "quad"), default="spero")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: until Ctrl-C)")
    args = ap.parse_args(argv)
    sim = RealtimeSim(args.fc1_port, args.fc2_port, plant=args.plant)
    try:
        sim.run(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
