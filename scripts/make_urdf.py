"""Write urdf/terminatorbot.urdf and urdf/terminatorbot.srdf from the dimensions below.

The URDF is committed; this script documents where its numbers come from and recomputes the
inertias from the shapes so that no placeholder value sneaks in. Provenance of every number is in
urdf/README.md. Run: python scripts/make_urdf.py [--out-dir urdf]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

# Published: 75 mm diameter, 8 in long (TerminatorBot, Voyles et al.). Everything else assumed.
DIMENSIONS = {
    "body_radius": 0.0375,
    "body_length": 0.2032,
    "body_mass": 0.55,
    "shoulder_lateral": 0.020,  # J1 axis offset from the body axis, m (inside the body)
    "shoulder_back": 0.025,  # J1/J2 centre behind the front face, m
    "shoulder_mass": 0.010,
    "shoulder_radius": 0.008,
    "upper_arm_length": 0.060,
    "upper_arm_radius": 0.006,
    "upper_arm_mass": 0.040,
    "forearm_length": 0.070,
    "forearm_radius": 0.005,
    "forearm_mass": 0.030,
    "tip_diameter": 0.025,
    "tip_width": 0.020,
    "tip_mass": 0.015,
}

LIMITS_DEG = {"shoulder_roll": (-180, 180), "shoulder_pitch": (-135, 135), "elbow_flex": (-90, 150)}
EFFORT_NM = 1.0
VELOCITY_RAD_S = 2.0


def cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float]:
    """Return (axial, transverse) moments of inertia of a solid cylinder, kg m^2."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return axial, transverse


def inertial(mass: float, xyz: str, ixx: float, iyy: float, izz: float) -> str:
    """Return an <inertial> element with a diagonal inertia tensor."""
    return (
        f'    <inertial>\n      <origin xyz="{xyz}" rpy="0 0 0"/>\n'
        f'      <mass value="{mass:.6g}"/>\n'
        f'      <inertia ixx="{ixx:.6e}" ixy="0" ixz="0" iyy="{iyy:.6e}" iyz="0" '
        f'izz="{izz:.6e}"/>\n'
        "    </inertial>\n"
    )


def shape(tag: str, xyz: str, rpy: str, geometry: str, material: str = "") -> str:
    """Return a <visual> or <collision> element."""
    mat = f'      <material name="{material}"/>\n' if material else ""
    return (
        f'    <{tag}>\n      <origin xyz="{xyz}" rpy="{rpy}"/>\n'
        f"      <geometry>{geometry}</geometry>\n{mat}    </{tag}>\n"
    )


def link(name: str, body: str = "") -> str:
    """Return a <link> element."""
    return f'  <link name="{name}">\n{body}  </link>\n' if body else f'  <link name="{name}"/>\n'


def joint(name: str, kind: str, parent: str, child: str, xyz: str, axis: str = "", lim=None) -> str:
    """Return a <joint> element; revolute joints get an axis and limits (deg in, rad out)."""
    out = (
        f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n    <origin xyz="{xyz}" rpy="0 0 0"/>\n'
    )
    if kind == "revolute":
        lo, hi = (math.radians(v) for v in lim)
        out += (
            f'    <axis xyz="{axis}"/>\n'
            f'    <limit lower="{lo:.6f}" upper="{hi:.6f}" effort="{EFFORT_NM}" '
            f'velocity="{VELOCITY_RAD_S}"/>\n'
        )
    return out + "  </joint>\n"


def arm(side: str, d: dict[str, float]) -> str:
    """Return the links and joints of one arm; the right arm mirrors the left in x = 0."""
    sign = -1.0 if side == "left" else 1.0  # +x is the robot's right (y forward, z up)
    roll_axis = "0 1 0" if side == "left" else "0 -1 0"  # mirrored: same q gives mirrored pose
    half_pi = f"{math.pi / 2:.9f}"
    ua, fa = d["upper_arm_length"], d["forearm_length"]
    s_ax, s_tr = cylinder_inertia(
        d["shoulder_mass"], d["shoulder_radius"], 2 * d["shoulder_radius"]
    )
    u_ax, u_tr = cylinder_inertia(d["upper_arm_mass"], d["upper_arm_radius"], ua)
    f_ax, f_tr = cylinder_inertia(d["forearm_mass"], d["forearm_radius"], fa)
    t_ax, t_tr = cylinder_inertia(d["tip_mass"], d["tip_diameter"] / 2, d["tip_width"])
    cyl = '<cylinder radius="{r:.6g}" length="{l:.6g}"/>'
    upper = cyl.format(r=d["upper_arm_radius"], l=ua)
    fore = cyl.format(r=d["forearm_radius"], l=fa)
    tip = cyl.format(r=d["tip_diameter"] / 2, l=d["tip_width"])
    out = link(
        f"{side}_shoulder",
        inertial(d["shoulder_mass"], "0 0 0", s_tr, s_ax, s_tr)
        + shape(
            "visual",
            "0 0 0",
            f"{half_pi} 0 0",
            cyl.format(r=d["shoulder_radius"], l=2 * d["shoulder_radius"]),
            "arm",
        ),
    )
    out += link(
        f"{side}_upper_arm",
        inertial(d["upper_arm_mass"], f"0 {ua / 2:.6g} 0", u_tr, u_ax, u_tr)
        + shape("visual", f"0 {ua / 2:.6g} 0", f"{half_pi} 0 0", upper, "arm")
        + shape("collision", f"0 {ua / 2:.6g} 0", f"{half_pi} 0 0", upper),
    )
    out += link(
        f"{side}_forearm",
        inertial(d["forearm_mass"], f"0 {fa / 2:.6g} 0", f_tr, f_ax, f_tr)
        + shape("visual", f"0 {fa / 2:.6g} 0", f"{half_pi} 0 0", fore, "arm")
        + shape("collision", f"0 {fa / 2:.6g} 0", f"{half_pi} 0 0", fore),
    )
    # Fingertip wheel: axis along the pitch axis (x), so it rolls in the arm's plane (Fig. 5).
    out += link(
        f"{side}_fingertip_link",
        inertial(d["tip_mass"], "0 0 0", t_ax, t_tr, t_tr)
        + shape("visual", "0 0 0", f"0 {half_pi} 0", tip, "tip")
        + shape("collision", "0 0 0", f"0 {half_pi} 0", tip),
    )
    out += link(f"{side}_elbow") + link(f"{side}_fingertip")
    shoulder_xyz = f"{sign * d['shoulder_lateral']:.6g} {-d['shoulder_back']:.6g} 0"
    out += joint(
        f"{side}_shoulder_roll",
        "revolute",
        "body",
        f"{side}_shoulder",
        shoulder_xyz,
        roll_axis,
        LIMITS_DEG["shoulder_roll"],
    )
    out += joint(
        f"{side}_shoulder_pitch",
        "revolute",
        f"{side}_shoulder",
        f"{side}_upper_arm",
        "0 0 0",
        "1 0 0",
        LIMITS_DEG["shoulder_pitch"],
    )
    out += joint(
        f"{side}_elbow_flex",
        "revolute",
        f"{side}_upper_arm",
        f"{side}_forearm",
        f"0 {ua:.6g} 0",
        "-1 0 0",
        LIMITS_DEG["elbow_flex"],
    )
    out += joint(
        f"{side}_fingertip_mount",
        "fixed",
        f"{side}_forearm",
        f"{side}_fingertip_link",
        f"0 {fa:.6g} 0",
    )
    out += joint(f"{side}_elbow_frame", "fixed", f"{side}_forearm", f"{side}_elbow", "0 0 0")
    out += joint(
        f"{side}_fingertip_frame", "fixed", f"{side}_fingertip_link", f"{side}_fingertip", "0 0 0"
    )
    return out


def urdf_text(d: dict[str, float]) -> str:
    """Return the whole URDF for dimensions `d` (m, kg)."""
    r, length, m = d["body_radius"], d["body_length"], d["body_mass"]
    b_ax, b_tr = cylinder_inertia(m, r, length)
    body_geom = f'<cylinder radius="{r:.6g}" length="{length:.6g}"/>'
    centre = f"0 {-length / 2:.6g} 0"
    rpy = f"{math.pi / 2:.9f} 0 0"
    body = link(
        "body",
        inertial(m, centre, b_tr, b_ax, b_tr)
        + shape("visual", centre, rpy, body_geom, "body")
        + shape("collision", centre, rpy, body_geom),
    )
    return (
        '<?xml version="1.0"?>\n'
        "<!-- Generated by scripts/make_urdf.py; dimensions and provenance in urdf/README.md. -->\n"
        "<!-- Frame: origin at the front centre of the body, y forward, z up, x to the right. -->\n"
        '<robot name="terminatorbot">\n'
        '  <material name="body"><color rgba="0.85 0.45 0.10 1"/></material>\n'
        '  <material name="arm"><color rgba="0.20 0.35 0.75 1"/></material>\n'
        '  <material name="tip"><color rgba="0.10 0.10 0.10 1"/></material>\n'
        + body
        + arm("left", d)
        + arm("right", d)
        + "</robot>\n"
    )


def srdf_text() -> str:
    """Return the SRDF listing the link pairs that must not count as collisions."""
    pairs = []
    for side in ("left", "right"):
        pairs += [
            ("body", f"{side}_shoulder", "Adjacent"),
            ("body", f"{side}_upper_arm", "Never"),  # the body is hollowed around the upper arm
            (f"{side}_shoulder", f"{side}_upper_arm", "Adjacent"),
            (f"{side}_upper_arm", f"{side}_forearm", "Adjacent"),
            (f"{side}_forearm", f"{side}_fingertip_link", "Adjacent"),
        ]
    rows = "".join(
        f'  <disable_collisions link1="{a}" link2="{b}" reason="{why}"/>\n' for a, b, why in pairs
    )
    return f'<?xml version="1.0"?>\n<robot name="terminatorbot">\n{rows}</robot>\n'


def main() -> None:
    """Write the URDF and SRDF."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out-dir", default=str(Path(__file__).resolve().parents[1] / "urdf"))
    out = Path(parser.parse_args().out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "terminatorbot.urdf").write_text(urdf_text(DIMENSIONS))
    (out / "terminatorbot.srdf").write_text(srdf_text())
    print(f"wrote {out / 'terminatorbot.urdf'} and {out / 'terminatorbot.srdf'}")


if __name__ == "__main__":
    main()
