"""The Vicon emulator's per-frame fast path (items encoded once per object, names checked once) against
the emulator as first written, kept here as the reference: the same datagrams, frame for frame, for random
poses and every option (noise, dropouts, latency, frozen frames, jumps, decoys, lever arm, rotor and wing
objects), and the same error for a bad name at the same frame."""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Sequence

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.interfaces import PlantTruth
from sim.vicon import (
    Quat,
    Vec3,
    ViconEmulator,
    ViconEmulatorConfig,
    ViconObject,
    _axis_quat,
    _rotate,
    encode_frame,
    euler_xyz_from_quat,
    frd_ned_to_flu_room,
    gauss6,
    ned_to_room,
    quat_mul,
)

pytestmark = pytest.mark.unit


def _in_windows(t: float, windows: Sequence[tuple[float, float]]) -> bool:
    return any(t0 <= t < t1 for t0, t1 in windows)


class ReferenceEmulator:
    """sim/vicon.py's ViconEmulator before the fast path (ViconObjects queued, encode_frame per frame)."""

    def __init__(self, cfg: ViconEmulatorConfig, seed: int) -> None:
        self.cfg = cfg
        self._rng = random.Random(seed)
        self._frame_number = cfg.first_frame_number
        self._queue: deque[list[ViconObject]] = deque()
        self._last: list[bytes] = []
        self._last_objects: list[ViconObject] = []
        self._forced_dropout = False
        self._jump: Vec3 | None = None
        self.frames_sent = 0

    def frame(self, t_s: float, truth: PlantTruth) -> list[bytes]:
        cfg = self.cfg
        if _in_windows(t_s, cfg.freeze_windows_s) and self._last:
            self.frames_sent += 1
            if cfg.freeze_repeats_bytes:
                return list(self._last)
            self._last = encode_frame(self._frame_number, self._last_objects, cfg.block_size)
            self._frame_number = (self._frame_number + 1) & 0xFFFFFFFF
            return list(self._last)
        self._queue.append(self._measure(t_s, truth))
        if len(self._queue) <= cfg.latency_frames:
            return []
        objects = self._queue.popleft()
        datagrams = encode_frame(self._frame_number, objects, cfg.block_size)
        self._last_objects = objects
        self._frame_number = (self._frame_number + 1) & 0xFFFFFFFF
        self._last = datagrams
        self.frames_sent += 1
        return datagrams

    def _measure(self, t_s: float, truth: PlantTruth) -> list[ViconObject]:
        cfg = self.cfg
        gauss = self._rng.gauss
        q_body = truth.q_frd_to_ned_wxyz
        pos = truth.pos_ned_m
        lever = _rotate(q_body, cfg.lever_arm_frd_m)
        jump: Vec3 = (0.0, 0.0, 0.0)
        if cfg.jump_at_s is not None and t_s >= cfg.jump_at_s:
            jump = cfg.jump_offset_ned_m
        if self._jump is not None:
            jump = (jump[0] + self._jump[0], jump[1] + self._jump[1], jump[2] + self._jump[2])
        occluded_all = self._forced_dropout or _in_windows(t_s, cfg.dropout_windows_s)

        def make(name: str, p_ned: Vec3, q_ned: Quat) -> ViconObject:
            drop = self._rng.random() < cfg.dropout_probability
            n = [gauss(0.0, 1.0) for _ in range(6)]
            if occluded_all or drop:
                return ViconObject(name, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            p = ned_to_room((p_ned[0] + jump[0], p_ned[1] + jump[1], p_ned[2] + jump[2]))
            e = euler_xyz_from_quat(frd_ned_to_flu_room(q_ned))
            sp, sa = cfg.pos_noise_mm, cfg.angle_noise_rad
            return ViconObject(
                name,
                (p[0] * 1000.0 + sp * n[0], p[1] * 1000.0 + sp * n[1], p[2] * 1000.0 + sp * n[2]),
                (e[0] + sa * n[3], e[1] + sa * n[4], e[2] + sa * n[5]),
            )

        vehicle = [make(cfg.body_name, (pos[0] + lever[0], pos[1] + lever[1], pos[2] + lever[2]), q_body)]
        if cfg.rotor_name is not None or cfg.wing_name is not None:
            off = _rotate(q_body, (-truth.cop_rail_m, 0.0, 0.0))
            p_rotor = (pos[0] + off[0], pos[1] + off[1], pos[2] + off[2])
            q_rotor = quat_mul(q_body, _axis_quat(2, truth.rotor_angle_rad))
            if cfg.rotor_name is not None:
                vehicle.append(make(cfg.rotor_name, p_rotor, q_rotor))
            if cfg.wing_name is not None:
                axis = 0 if cfg.wing_flip_axis == "x" else 1
                q_wing = quat_mul(q_rotor, _axis_quat(axis, math.radians(truth.wing_flip_deg)))
                vehicle.append(make(cfg.wing_name, p_rotor, q_wing))
        decoys = list(cfg.decoys)
        return decoys + vehicle if cfg.decoys_first else vehicle + decoys


def truth_at(pos: Vec3, q: Quat, rotor: float, flip: float, rail: float) -> PlantTruth:
    return PlantTruth(
        0.0, pos, (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), rotor, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, rail, flip,
        False, (0.0, 0.0, 0.0, 0.0), False, 0.0,
    )  # fmt: skip


def unit_quat(v: Sequence[float]) -> Quat:
    n = math.sqrt(sum(x * x for x in v)) or 1.0
    return (v[0] / n, v[1] / n, v[2] / n, v[3] / n)


coord = st.floats(-20.0, 20.0)
configs = st.builds(
    ViconEmulatorConfig,
    block_size=st.sampled_from([256, 512, 1024]),
    first_frame_number=st.sampled_from([1, 0xFFFFFFFE]),
    rotor_name=st.sampled_from([None, "SPERO_rotor"]),
    wing_name=st.sampled_from([None, "SPERO_wing"]),
    wing_flip_axis=st.sampled_from(["x", "y"]),
    lever_arm_frd_m=st.sampled_from([(0.0, 0.0, 0.0), (0.05, -0.02, 0.1)]),
    decoys=st.sampled_from([(), tuple(ViconObject(f"decoy{i}", (1.0, -2.0, 3.0), (0.1, 0.2, 0.3)) for i in range(5))]),
    decoys_first=st.booleans(),
    pos_noise_mm=st.sampled_from([0.0, 0.3]),
    latency_frames=st.integers(0, 3),
    dropout_probability=st.sampled_from([0.0, 0.3]),
    dropout_windows_s=st.sampled_from([(), ((0.05, 0.12),)]),
    freeze_windows_s=st.sampled_from([(), ((0.08, 0.15),)]),
    freeze_repeats_bytes=st.booleans(),
    jump_at_s=st.sampled_from([None, 0.1]),
    jump_offset_ned_m=st.sampled_from([(0.0, 0.0, 0.0), (0.5, -0.25, 0.0)]),
)


@settings(max_examples=80, deadline=None)
@given(
    cfg=configs,
    seed=st.integers(0, 1000),
    poses=st.lists(
        st.tuples(
            st.tuples(coord, coord, coord),
            st.tuples(*(st.floats(-1.0, 1.0),) * 4),
            st.floats(-math.pi, math.pi),
            st.floats(0.0, 190.0),
            st.floats(0.0, 0.1),
        ),
        min_size=1,
        max_size=25,
    ),
)
def test_fast_emulator_sends_the_reference_datagrams(
    cfg: ViconEmulatorConfig, seed: int, poses: list[tuple[Vec3, tuple[float, ...], float, float, float]]
) -> None:
    fast, ref = ViconEmulator(cfg, seed=seed), ReferenceEmulator(cfg, seed=seed)
    for i, (pos, q, rotor, flip, rail) in enumerate(poses):
        t = i * 0.01
        if i == 3:
            fast.set_dropout(True)
            ref._forced_dropout = True
        if i == 5:
            fast.set_dropout(False)
            ref._forced_dropout = False
        if i == 7:
            fast.set_jump((0.0, 1.0, -0.5))
            ref._jump = (0.0, 1.0, -0.5)
        truth = truth_at(pos, unit_quat(q), rotor, flip, rail)
        assert fast.frame(t, truth) == ref.frame(t, truth)
    assert fast.frames_sent == ref.frames_sent


def test_a_bad_object_name_fails_at_the_same_frame_with_the_same_error() -> None:
    for latency in (0, 2):
        cfg = ViconEmulatorConfig(rotor_name="a-name-much-too-long-for-vicon", latency_frames=latency)
        fast, ref = ViconEmulator(cfg, seed=1), ReferenceEmulator(cfg, seed=1)
        truth = truth_at((0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0)
        for i in range(latency):
            assert fast.frame(i * 0.01, truth) == ref.frame(i * 0.01, truth) == []
        with pytest.raises(ValueError, match="vicon object name 'a-name-much-too-long-for-vicon'") as fast_err:
            fast.frame(0.5, truth)
        with pytest.raises(ValueError, match="vicon object name") as ref_err:
            ref.frame(0.5, truth)
        assert str(fast_err.value) == str(ref_err.value)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32), calls=st.lists(st.sampled_from(["gauss6", "gauss", "random"]), max_size=12))
def test_gauss6_draws_what_six_gauss_calls_draw(seed: int, calls: list[str]) -> None:
    """Six ``gauss(0, 1)`` at once: the same values and the same generator state after, whatever came before (a
    pair half drawn included)."""
    fast, ref = random.Random(seed), random.Random(seed)
    for call in calls:
        if call == "gauss6":
            got = gauss6(fast)
            want = tuple(ref.gauss(0.0, 1.0) for _ in range(6))
            assert [repr(x) for x in got] == [repr(x) for x in want]
        elif call == "gauss":
            assert fast.gauss(0.0, 1.0) == ref.gauss(0.0, 1.0)
        else:
            assert fast.random() == ref.random()
        assert fast.getstate() == ref.getstate()
        assert fast.gauss_next == ref.gauss_next
