"""The worlds the sim can fly in: ``room`` (the rig's disturbances, the default) and ``ideal`` (none).

A profile names every disturbance with its figure and where that figure comes from (a source or a stated
assumption). ``Profile.realise(seed)`` draws the per-vehicle quantities (CG offset, motor mismatch) from the
seed and returns what the world is built from: the plant's settings, the Vicon emulator's noise and marker
lever arm, and the mocap link. The same seed gives the same vehicle and the same room.

What each disturbance does in the plant: sim/plant_config.py (the fields) and sim/README.md ("Profiles").
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from sim.mocap_link import IdealMocapLink, MocapLink
from sim.plant_config import IDEAL_IMU, PIXHAWK_6X_IMU, ImuConfig, PlantConfig
from sim.px4.common import BatteryModel
from sim.vicon import ViconEmulatorConfig
from sim.wifi_link import WifiLinkConfig, WifiMocapLink
from spero_onboard.core.params import GRAVITY_M_S2, PAPER

_BATTERY = BatteryModel()
_VICON = ViconEmulatorConfig()
#: The quads' load in hover (their thrust over its maximum): what the battery sag below is scaled by.
HOVER_LOAD = PAPER.mass_kg * GRAVITY_M_S2 / (4.0 * PAPER.quad_max_thrust_n)


@dataclass(frozen=True, slots=True)
class Profile:
    name: str
    description: str
    # --- air -------------------------------------------------------------------------------------------
    # Indoor turbulence, per NED axis (m/s std-dev): HVAC draughts and the vehicle's own recirculated
    # downwash in an enclosed flight room. Assumption: "a few tenths of a m/s" (issue 18), less vertically.
    turbulence_sigma_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Dryden length scale: room-sized eddies (the paper's room is 12 m x 12 m x 7.5 m). Assumption.
    turbulence_length_m: float = 2.0
    # Rotor drag, N per N of thrust per m/s of air speed (horizontal): the linear rotor-drag coefficients
    # identified for small quadrotors are a few tenths of 1/s (e.g. Faessler, Franchi, Scaramuzza, RA-L 2018),
    # i.e. about 0.04 s/m once divided by g. Assumption for SPERO's quads; it is what lets the air push the
    # vehicle (its body drag, CdA 0.05 m^2, gives only millinewtons at these speeds).
    rotor_drag_s_per_m: float = 0.0
    # --- the vehicle as built --------------------------------------------------------------------------
    # CG offset from the thrust centre, std-dev per body axis (m): the design puts the CG on the rotor axis and
    # the counterbalances' torque centre (paper, appendix: C_g,x = 0 in VTOL); the paper blames a misalignment
    # for its x/y drift during yaw inputs. Assumption: a build tolerance of a few millimetres.
    cg_offset_sigma_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Motor-to-motor thrust and torque mismatch, std-dev of each motor's factor. Assumption: "a few percent"
    # (issue 18), what a batch of hobby motors and propellers spreads by.
    thrust_mismatch_sigma: float = 0.0
    torque_mismatch_sigma: float = 0.0
    # Main rotor once-per-revolution ripple: a mass imbalance of 1 % of the wings' 0.34 kg (paper table) at the
    # 0.10 m axis-to-CoP distance (3.4e-4 kg m), and a 5 % lift difference between the flipped and the fixed
    # wing. Assumptions.
    rotor_imbalance_kg_m: float = 0.0
    rotor_lift_1p_fraction: float = 0.0
    # Battery sag: the voltage falls at the rate the emulated boards report (sim/px4/common.py BatteryModel,
    # per cell: sag_v_per_cell_per_s at hover load, load_sag_v_per_cell at full load), thrust with its square.
    battery_sag_per_s: float = 0.0
    battery_load_sag: float = 0.0
    # --- mocap -----------------------------------------------------------------------------------------
    # Vicon's own noise (sub-millimetre, per axis) and per Euler angle: the emulator's defaults.
    vicon_pos_noise_mm: float = _VICON.pos_noise_mm
    vicon_angle_noise_rad: float = _VICON.angle_noise_rad
    # The WiFi hop to the Pi (sim/wifi_link.py has each figure's source); None: the ideal link.
    wifi: WifiLinkConfig | None = None
    # --- the boards' sensors -------------------------------------------------------------------------------
    # Each emulated board's IMU (sim/plant_config.py ImuConfig has the figures and their sources); the ideal
    # world's has no noise and no bias.
    imu: ImuConfig = IDEAL_IMU

    def realise(self, seed: int) -> Realisation:
        """This profile's world for ``seed``: the vehicle's drawn quantities and the room's settings."""
        # every draw is made whatever its sigma, so switching one disturbance off (bench/disturbances.py) leaves
        # the others' draws as they were
        rng = random.Random(f"profile-{self.name}-{seed}")
        cg = tuple(round(rng.gauss(0.0, 1.0) * s, 5) + 0.0 for s in self.cg_offset_sigma_frd_m)
        ts, ks = self.thrust_mismatch_sigma, self.torque_mismatch_sigma

        def factors(n: int, sigma: float) -> tuple[float, ...]:
            # each draw clipped to 3 sigma: a motor 10 % off would be replaced, not flown
            return tuple(round(1.0 + max(-3.0, min(3.0, rng.gauss(0.0, 1.0))) * sigma, 5) for _ in range(n))

        quad_thrust = factors(4, ts)
        quad_torque = factors(4, ks)
        cb_thrust = factors(2, ts)
        rotor_torque = factors(1, ks)[0]
        plant = replace(
            PlantConfig(),
            turbulence_sigma_ned_m_s=self.turbulence_sigma_ned_m_s,
            turbulence_length_m=self.turbulence_length_m,
            rotor_drag_s_per_m=self.rotor_drag_s_per_m,
            cg_offset_frd_m=(cg[0], cg[1], cg[2]),
            quad_thrust_scale=(quad_thrust[0], quad_thrust[1], quad_thrust[2], quad_thrust[3]),
            quad_torque_scale=(quad_torque[0], quad_torque[1], quad_torque[2], quad_torque[3]),
            cb_thrust_scale=(cb_thrust[0], cb_thrust[1]),
            rotor_torque_scale=rotor_torque,
            rotor_imbalance_kg_m=self.rotor_imbalance_kg_m,
            rotor_lift_1p_fraction=self.rotor_lift_1p_fraction,
            battery_sag_per_s=self.battery_sag_per_s,
            battery_load_sag=self.battery_load_sag,
        )
        plant.validate()
        # the mocap body's origin is the thrust centre (where the rig's Vicon body is defined), -cg from the CG
        lever = (-cg[0] + 0.0, -cg[1] + 0.0, -cg[2] + 0.0)
        return Realisation(
            profile=self,
            seed=seed,
            plant=plant,
            vicon_pos_noise_mm=self.vicon_pos_noise_mm,
            vicon_angle_noise_rad=self.vicon_angle_noise_rad,
            marker_lever_arm_frd_m=lever,
        )


@dataclass(frozen=True, slots=True)
class Realisation:
    """One seed's world: what sim/world.py builds the plant, the Vicon emulator and the mocap link from."""

    profile: Profile
    seed: int
    plant: PlantConfig
    vicon_pos_noise_mm: float
    vicon_angle_noise_rad: float
    marker_lever_arm_frd_m: tuple[float, float, float]
    extra: dict[str, Any] = field(default_factory=dict)

    def vicon_config(self, base: ViconEmulatorConfig) -> ViconEmulatorConfig:
        return replace(
            base,
            pos_noise_mm=self.vicon_pos_noise_mm,
            angle_noise_rad=self.vicon_angle_noise_rad,
            lever_arm_frd_m=self.marker_lever_arm_frd_m,
        )

    def mocap_link(self) -> MocapLink:
        wifi = self.profile.wifi
        return IdealMocapLink() if wifi is None else WifiMocapLink(wifi, seed=self.seed)

    def summary(self) -> dict[str, Any]:
        """What report.json says about the world: the profile's name and this seed's drawn vehicle."""
        p = self.plant
        return {
            "name": self.profile.name,
            "description": self.profile.description,
            "seed": self.seed,
            "turbulence_sigma_ned_m_s": list(p.turbulence_sigma_ned_m_s),
            "turbulence_length_m": p.turbulence_length_m,
            "rotor_drag_s_per_m": p.rotor_drag_s_per_m,
            "cg_offset_frd_m": list(p.cg_offset_frd_m),
            "quad_thrust_scale": list(p.quad_thrust_scale),
            "quad_torque_scale": list(p.quad_torque_scale),
            "cb_thrust_scale": list(p.cb_thrust_scale),
            "rotor_torque_scale": p.rotor_torque_scale,
            "rotor_imbalance_kg_m": p.rotor_imbalance_kg_m,
            "rotor_lift_1p_fraction": p.rotor_lift_1p_fraction,
            "battery_sag_per_s": p.battery_sag_per_s,
            "battery_load_sag": p.battery_load_sag,
            "vicon_pos_noise_mm": self.vicon_pos_noise_mm,
            "vicon_angle_noise_rad": self.vicon_angle_noise_rad,
            "marker_lever_arm_frd_m": list(self.marker_lever_arm_frd_m),
            "wifi": None if self.profile.wifi is None else asdict(self.profile.wifi),
            "imu": asdict(self.profile.imu),
        }


IDEAL = Profile(
    name="ideal",
    description="no disturbances: still air, the vehicle as designed, mocap on every tick without latency or "
    "loss (Vicon's own sub-mm noise only); for tests that need exact figures",
)

ROOM = Profile(
    name="room",
    description="the rig: indoor turbulence with rotor drag, a CG offset from the thrust centre, motor "
    "mismatch, rotor 1/rev ripple, battery sag, mocap over WiFi (latency, jitter, bursts, loss, outages)",
    turbulence_sigma_ned_m_s=(0.2, 0.2, 0.1),
    turbulence_length_m=2.0,
    rotor_drag_s_per_m=0.04,
    cg_offset_sigma_frd_m=(0.005, 0.005, 0.0),
    thrust_mismatch_sigma=0.02,
    torque_mismatch_sigma=0.03,
    rotor_imbalance_kg_m=0.01 * PAPER.wing_mass_kg * PAPER.r_cop_m,
    rotor_lift_1p_fraction=0.05,
    battery_sag_per_s=_BATTERY.sag_v_per_cell_per_s / _BATTERY.full_v_per_cell / HOVER_LOAD,
    battery_load_sag=_BATTERY.load_sag_v_per_cell / _BATTERY.full_v_per_cell,
    wifi=WifiLinkConfig(),
    imu=PIXHAWK_6X_IMU,
)

PROFILES: dict[str, Profile] = {p.name: p for p in (ROOM, IDEAL)}
DEFAULT_PROFILE = "room"


def profile_named(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown sim profile {name!r}; known: {', '.join(PROFILES)}") from None
