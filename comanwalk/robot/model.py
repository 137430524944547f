"""COMAN's lower body: the single place that knows the robot (paper §2.1).

Everything robot-specific lives here: the joint order, which joints are series-elastic,
the actuator figures, the link table, the foot sole and its four contact corners, and
the path of the generated URDF. The numbers come from
``comanwalk/data/coman_lower_body.json``, a table compiled from the IIT COMAN URDF
(ADVRHumanoids/iit-coman-ros-pkg, commit a16270b, BSD-3-Clause) and H. Dallali's Robotran
simulator (HDallali/CoManRobotranSimulator, commit 6b3cc1b) for the drive parameters.

Frames: every link frame is parallel to the Waist (pelvis) frame at q = 0; x forward,
y left, z up. Joint origins are the child frame expressed in the parent frame [m].

Readings of the source's inconsistencies (see the reference ``.md``):

* **WaistLat axis** — the URDF tilts it 20° up from +x in the x-z plane; the Robotran model
  uses a plain x axis. We keep the URDF's tilted axis (the primary source).
* **DWL/DWS inertials** — swapped between the URDF and the Robotran model. We keep the
  URDF's assignment (DWL 0.546 kg, DWS 0.754 kg); both links hang on one joint origin so
  the whole-body effect is a few grams of mass split.
* **Ankle height** — 0.090 m (URDF box sole), 0.0793 m (Robotran contact points) and
  0.0932 m (CAD mesh ground). We use 0.090 m, the URDF box sole, whose corners
  (x = +0.13 / −0.07 m, y = ±0.05 m in the ankle frame) are also the repository's foot
  reference frames (``ANKLE_HEIGHT_M``; a run can simulate another with
  ``sim.sole_height_m``, and ``comanwalk robustness`` tries 0.0793 m).
* **Upper body** — arms locked hanging straight down and lumped onto DWYTorso (the
  table's "DWYTorso + arms" body). The Xtion camera staff is *not* mounted in the default
  model (31.46 kg in all, matching the "about 31 kg" usually quoted and the 31.45 kg
  prototype that preceded the project); ``camera_staff=True`` selects the 32.05 kg variant.
  The 0.01 kg IMU is lumped onto the Waist at its mounting point.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

PACKAGE_DIR = Path(__file__).resolve().parent.parent
REFERENCE_JSON = PACKAGE_DIR / "data" / "coman_lower_body.json"
PROJECT_DIR = PACKAGE_DIR.parent
URDF_DIR = PROJECT_DIR / "urdf"
URDF_PATH = URDF_DIR / "coman.urdf"
URDF_PATH_CAMERA_STAFF = URDF_DIR / "coman_xtion.urdf"

GRAVITY_MPS2 = 9.81

#: The 15 actuated joints in the order used everywhere (URDF, PyBullet indices, arrays).
JOINT_NAMES: tuple[str, ...] = (
    "WaistLat",
    "WaistSag",
    "WaistYaw",
    "RHipSag",
    "RHipLat",
    "RHipYaw",
    "RKneeSag",
    "RAnkLat",
    "RAnkSag",
    "LHipSag",
    "LHipLat",
    "LHipYaw",
    "LKneeSag",
    "LAnkLat",
    "LAnkSag",
)
N_JOINTS = len(JOINT_NAMES)
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

#: Link names in URDF order; link i (i ≥ 1) is the child of joint i − 1, link 0 is the base.
LINK_NAMES: tuple[str, ...] = (
    "Waist",
    "DWL",
    "DWS",
    "DWYTorso",
    "RHipMot",
    "RThighUpLeg",
    "RThighLowLeg",
    "RLowLeg",
    "RFootmot",
    "RFoot",
    "LHipMot",
    "LThighUpLeg",
    "LThighLowLeg",
    "LLowLeg",
    "LFootmot",
    "LFoot",
)

#: Joints with a series spring on the real robot (RBE1211_CSD17_CoMan_drive.m, option 1):
#: the six leg pitch joints, WaistSag and WaistYaw. The others are stiff (harmonic drive,
#: some with an extra stiff stage).
SERIES_ELASTIC_JOINTS: frozenset[str] = frozenset(
    {"WaistSag", "WaistYaw", "RHipSag", "RKneeSag", "RAnkSag", "LHipSag", "LKneeSag", "LAnkSag"}
)
IS_SERIES_ELASTIC = np.array([n in SERIES_ELASTIC_JOINTS for n in JOINT_NAMES])

LEG_JOINTS = {
    side: tuple(f"{side}{j}" for j in ("HipSag", "HipLat", "HipYaw", "KneeSag", "AnkLat", "AnkSag"))
    for side in ("R", "L")
}
LEG_SLICES = {"R": slice(3, 9), "L": slice(9, 15)}
FOOT_LINKS = {"R": "RFoot", "L": "LFoot"}
FOOT_LINK_INDEX = {"R": LINK_NAMES.index("RFoot") - 1, "L": LINK_NAMES.index("LFoot") - 1}

# --- Actuator figures (reference table; "assumption" marks a proposed, unsourced value) ---
#: Series spring + harmonic drive combined [N·m/rad]; between the C simulator's 390 and the
#: theoretical 415 (RBE1211_CSD17_CoMan_drive.m, ActuatorStruct.c). Assumption.
SPRING_STIFFNESS_NM_PER_RAD = 400.0
#: Spring damping [N·m·s/rad]: the source's 0.0015 is almost none; 0.5 (≈ 3 % of critical)
#: is the reference's proposed value. Assumption.
SPRING_DAMPING_NMS_PER_RAD = 0.5
#: Harmonic-drive torsional stiffness of the stiff joints [N·m/rad]: 8.4e3 to 1.3e4 in the
#: source; we take the geometric middle of the range.
HARMONIC_DRIVE_STIFFNESS_NM_PER_RAD = 1.05e4
#: Damping we give the harmonic-drive "spring" [N·m·s/rad] (not in the source): it damps the
#: stiff link-side mode (hundreds of Hz) that a purely elastic drive would leave ringing.
HARMONIC_DRIVE_DAMPING_NMS_PER_RAD = 2.0
#: Rotor + wave generator inertia reflected through the 100:1 drive [kg·m²] (1.387e-5 × 100²).
MOTOR_INERTIA_KGM2 = 0.1387
#: Mechanical viscous friction of motor + gearbox, reflected [N·m·s/rad] (torque control; the
#: 25.3 N·m·s/rad back-EMF term would apply only under voltage drive).
MOTOR_DAMPING_NMS_PER_RAD = 0.2
#: Peak joint-side motor torque [N·m]: the URDF's 50 N·m, which the repository marks fake.
#: Assumption: plausible for a size-17 harmonic drive at 100:1.
MOTOR_TORQUE_LIMIT_NM = 50.0
#: Harmonic Drive CSD-17-2A reduction ρ (RBE1211_CSD17_CoMan_drive.m).
GEAR_RATIO = 100.0
#: Kollmorgen RBE 1211 torque constant K_t [N·m/A] (RBE1211_CSD17_CoMan_drive.m).
MOTOR_TORQUE_CONSTANT_NM_PER_A = 0.041
#: Its back-EMF constant K_b [V·s/rad], equal to K_t in SI units (same file).
MOTOR_BACK_EMF_V_PER_RAD_S = 0.041
#: Winding resistance R [Ω] (same file).
MOTOR_RESISTANCE_OHM = 0.664
#: Winding inductance L [H]: 0.32 mH (same file); L/R = 0.48 ms.
MOTOR_INDUCTANCE_H = 0.32e-3
#: Drive supply saturation [V]: ±40 V, a limit of the first author's C simulator of these
#: drives (ActuatorStruct.c), not a motor rating.
DRIVE_VOLTAGE_LIMIT_V = 40.0
#: Drive current saturation [A]: ±50 A, the same simulator's limit (ActuatorStruct.c); at the
#: joint it caps the motor torque at ρ K_t · 50 A = 205 N·m.
DRIVE_CURRENT_LIMIT_A = 50.0

# --- Feet (Foot link frame = ankle frame) ---
ANKLE_HEIGHT_M = 0.09
SOLE_SIZE_M = (0.20, 0.10, 0.04)
SOLE_BOX_CENTER_M = (0.03, 0.0, -0.07)
#: The four sole corners in the ankle (Foot link) frame [m]: toe-left, toe-right,
#: heel-right, heel-left. Contact acts only at these points (paper §2.2, Table 1).
SOLE_CORNERS_M = np.array(
    [
        [0.13, 0.05, -0.09],
        [0.13, -0.05, -0.09],
        [-0.07, -0.05, -0.09],
        [-0.07, 0.05, -0.09],
    ]
)
TOE_X_M = 0.13
HEEL_X_M = -0.07

# --- Geometry used by the kinematics ---
HIP_CENTER_M = {"R": np.array([0.0, -0.0726, 0.0]), "L": np.array([0.0, 0.0726, 0.0])}
HIP_WIDTH_M = 0.1452
THIGH_LENGTH_M = 0.2258  # hip centre to knee
SHANK_LENGTH_M = 0.2010  # knee to ankle


@lru_cache(maxsize=1)
def reference_table() -> dict:
    """The reference data table (parsed JSON)."""
    return json.loads(REFERENCE_JSON.read_text())


@dataclass(frozen=True)
class Link:
    """One rigid link of the model, with its parent joint.

    Attributes:
        name: link name.
        parent: index of the parent link in :data:`LINK_NAMES` (−1 for the base).
        joint: name of the joint that moves it ("" for the base).
        origin_m: child frame origin in the parent link frame [m].
        axis: unit joint axis in the child (= parent, at q = 0) frame.
        limits_rad: joint position limits [rad].
        mass_kg: link mass [kg].
        com_m: centre of mass in the link frame [m].
        inertia_kgm2: 3×3 inertia about the CoM, axes of the link frame [kg·m²].
    """

    name: str
    parent: int
    joint: str
    origin_m: np.ndarray
    axis: np.ndarray
    limits_rad: tuple[float, float]
    mass_kg: float
    com_m: np.ndarray
    inertia_kgm2: np.ndarray


def _inertia_matrix(d: dict) -> np.ndarray:
    return np.array(
        [
            [d["ixx"], d["ixy"], d["ixz"]],
            [d["ixy"], d["iyy"], d["iyz"]],
            [d["ixz"], d["iyz"], d["izz"]],
        ]
    )


def _lump(m1, c1, i1, m2, c2, i2):
    """Mass, CoM and inertia (about the new CoM) of two rigid bodies in one frame."""
    m = m1 + m2
    c = (m1 * c1 + m2 * c2) / m
    inertia = np.zeros((3, 3))
    for mi, ci, ii in ((m1, c1, i1), (m2, c2, i2)):
        r = ci - c
        rr = (r[0] * r[0] + r[1] * r[1]) + r[2] * r[2]  # written out: no BLAS (comanwalk.exact)
        inertia += ii + mi * (rr * np.eye(3) - r[:, None] * r[None, :])
    return m, c, inertia


@lru_cache(maxsize=2)
def links(camera_staff: bool = False) -> tuple[Link, ...]:
    """The 16 links of the floating-base model in :data:`LINK_NAMES` order.

    Args:
        camera_staff: mount the 0.59 kg Xtion staff on the torso (default: not mounted).
    """
    table = reference_table()
    by_name = {lk["name"]: lk for lk in table["links"]}
    lumped = table["upper_body_lumped"][
        "DWYTorso_plus_arms_plus_xtion" if camera_staff else "DWYTorso_plus_arms"
    ]
    imu = next(f for f in table["fixed_frames"] if f.get("frame") == "imu_link" and "mass_kg" in f)
    imu_origin = next(
        f for f in table["fixed_frames"] if f.get("frame") == "imu_link" and "origin_xyz_m" in f
    )
    out = []
    for name in LINK_NAMES:
        src = by_name[name]
        mass = float(src["mass_kg"])
        com = np.array(src["com_m"], dtype=float)
        inertia = _inertia_matrix(src["inertia_kg_m2"])
        if name == "DWYTorso":
            # Replaced by the torso with the locked arms (and optionally the staff) as one body.
            mass = float(lumped["mass_kg"])
            com = np.array(lumped["com_m"], dtype=float)
            inertia = _inertia_matrix(lumped["inertia_about_com_kg_m2"])
        if name == "Waist":
            mass, com, inertia = _lump(
                mass,
                com,
                inertia,
                float(imu["mass_kg"]),
                np.array(imu_origin["origin_xyz_m"], dtype=float),
                np.eye(3) * 1e-6,
            )
        pj = src["parent_joint"]
        parent = -1 if src["parent_link"] is None else LINK_NAMES.index(src["parent_link"])
        if parent < 0:
            origin = np.zeros(3)
            axis = np.zeros(3)
            limits = (0.0, 0.0)
            joint = ""
        else:
            origin = np.array(pj["origin_xyz_m"], dtype=float)
            axis = np.array(pj["axis"], dtype=float)
            axis = axis / math.sqrt((axis[0] * axis[0] + axis[1] * axis[1]) + axis[2] * axis[2])
            limits = (float(pj["position_limit_rad"][0]), float(pj["position_limit_rad"][1]))
            joint = pj["name"]
        out.append(Link(name, parent, joint, origin, axis, limits, mass, com, inertia))
    # Joint order check: link i + 1 is moved by joint i.
    assert tuple(lk.joint for lk in out[1:]) == JOINT_NAMES
    return tuple(out)


def total_mass_kg(camera_staff: bool = False) -> float:
    """Whole-robot mass of the model [kg]."""
    return float(sum(lk.mass_kg for lk in links(camera_staff)))


def joint_limits_rad(camera_staff: bool = False) -> np.ndarray:
    """(15, 2) array of joint position limits [rad], in :data:`JOINT_NAMES` order."""
    return np.array([lk.limits_rad for lk in links(camera_staff)[1:]])


def urdf_path(camera_staff: bool = False) -> Path:
    """Path of the generated URDF for the chosen variant."""
    return URDF_PATH_CAMERA_STAFF if camera_staff else URDF_PATH
