"""Generate COMAN's lower-body URDF from the reference table (``python -m
comanwalk.robot.urdfgen``).

The URDF written here is committed under ``urdf/``; a test checks that it equals what this
generator produces, so the table in :mod:`comanwalk.robot.model` stays the single source.

Choices (see :mod:`comanwalk.robot.model` for the readings of the source's inconsistencies):

* The Waist is the root link, so PyBullet gives it the floating base.
* Joint damping and friction are zero: the actuator model (eq. 1) owns all joint damping.
* Geometry is primitive: a box per foot sole (0.20 × 0.10 × 0.04 m, the only collision
  shapes, for other tools; the simulator disables PyBullet contact and applies the paper's
  corner contact itself) and capsule/box visuals for the rest, for snapshots.
* Limits: the table's position limits; effort 50 N·m and velocity 4 rad/s are the
  repository's (declared fake) values, kept only as metadata — the simulator saturates the
  motor torque itself.
"""

from __future__ import annotations

from comanwalk.robot import model

_COLOURS = {
    "torso": "0.75 0.75 0.78 1",
    "leg": "0.30 0.45 0.70 1",
    "foot": "0.20 0.20 0.22 1",
    "joint": "0.85 0.55 0.15 1",
}


def _f(x: float) -> str:
    return f"{x:.10g}"


def _v(v) -> str:
    return " ".join(_f(float(x)) for x in v)


def _visuals(name: str, camera_staff: bool) -> list[str]:
    """Primitive visual shapes of one link, in its own frame."""
    out = []

    def cyl(xyz, rpy, radius, length, colour):
        out.append(
            f'    <visual><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'
            f'<geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>'
            f'<material name="{colour}"><color rgba="{_COLOURS[colour]}"/></material></visual>'
        )

    def box(xyz, size, colour):
        out.append(
            f'    <visual><origin xyz="{_v(xyz)}" rpy="0 0 0"/>'
            f'<geometry><box size="{_v(size)}"/></geometry>'
            f'<material name="{colour}"><color rgba="{_COLOURS[colour]}"/></material></visual>'
        )

    if name == "Waist":
        box((-0.01, 0.0, 0.05), (0.10, 0.20, 0.10), "torso")
    elif name == "DWYTorso":
        box((-0.02, 0.0, 0.09), (0.12, 0.22, 0.22), "torso")
        for y in (-0.13, 0.13):  # the locked arms, hanging straight down
            cyl((-0.012, y, 0.0), (0, 0, 0), 0.03, 0.42, "torso")
        if camera_staff:
            cyl((0.05, 0.0, 0.36), (0, 0, 0), 0.01, 0.24, "joint")
            box((0.055, 0.0, 0.48), (0.04, 0.18, 0.04), "foot")
    elif name.endswith("ThighLowLeg"):
        cyl((0.0, 0.0, -0.06), (0, 0, 0), 0.035, 0.12, "leg")
    elif name.endswith("ThighUpLeg"):
        cyl((0.0, 0.0, -0.05), (0, 0, 0), 0.035, 0.10, "leg")
    elif name.endswith("LowLeg"):
        cyl((0.0, 0.0, -0.10), (0, 0, 0), 0.03, 0.20, "leg")
        cyl((0.0, 0.0, 0.0), (1.5708, 0, 0), 0.038, 0.08, "joint")
    elif name.endswith("HipMot"):
        cyl((0.0, 0.0, 0.0), (1.5708, 0, 0), 0.035, 0.06, "joint")
    elif name.endswith("Footmot"):
        cyl((0.0, 0.0, 0.0), (0, 1.5708, 0), 0.03, 0.07, "joint")
    elif name.endswith("Foot"):
        box(model.SOLE_BOX_CENTER_M, model.SOLE_SIZE_M, "foot")
    return out


def build_urdf(camera_staff: bool = False) -> str:
    """The URDF text of the chosen model variant."""
    lks = model.links(camera_staff)
    staff = "with" if camera_staff else "without"
    lines = [
        '<?xml version="1.0"?>',
        "<!-- COMAN lower body (15 DoF + floating Waist), made by comanwalk.robot.urdfgen from",
        "     comanwalk/data/coman_lower_body.json (IIT iit-coman-ros-pkg a16270b, BSD-3-Clause;",
        f"     drive data from HDallali/CoManRobotranSimulator). Arms locked, {staff} Xtion staff.",
        "     Do not edit by hand: run `python -m comanwalk.robot.urdfgen`. -->",
        f'<robot name="coman{"_xtion" if camera_staff else ""}">',
    ]
    for lk in lks:
        i = lk.inertia_kgm2
        lines.append(f'  <link name="{lk.name}">')
        lines.append(
            f'    <inertial><origin xyz="{_v(lk.com_m)}" rpy="0 0 0"/>'
            f'<mass value="{_f(lk.mass_kg)}"/>'
            f'<inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}" '
            f'iyy="{_f(i[1, 1])}" iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/></inertial>'
        )
        lines.extend(_visuals(lk.name, camera_staff))
        if lk.name.endswith("Foot"):
            lines.append(
                f'    <collision><origin xyz="{_v(model.SOLE_BOX_CENTER_M)}" rpy="0 0 0"/>'
                f'<geometry><box size="{_v(model.SOLE_SIZE_M)}"/></geometry></collision>'
            )
        lines.append("  </link>")
    for lk in lks[1:]:
        parent = lks[lk.parent].name
        lo, hi = lk.limits_rad
        lines.append(f'  <joint name="{lk.joint}" type="revolute">')
        lines.append(f'    <parent link="{parent}"/><child link="{lk.name}"/>')
        lines.append(
            f'    <origin xyz="{_v(lk.origin_m)}" rpy="0 0 0"/><axis xyz="{_v(lk.axis)}"/>'
        )
        lines.append(
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="50" velocity="4"/>'
            '<dynamics damping="0" friction="0"/>'
        )
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_urdfs() -> list[str]:
    """Write both variants under ``urdf/``; returns the paths written."""
    model.URDF_DIR.mkdir(parents=True, exist_ok=True)
    written = []
    for staff in (False, True):
        path = model.urdf_path(staff)
        path.write_text(build_urdf(staff))
        written.append(str(path))
    return written


if __name__ == "__main__":  # pragma: no cover
    for p in write_urdfs():
        print(p)
