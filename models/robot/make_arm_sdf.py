"""Writes arm.sdf: one 6-DoF cobot arm (about 0.9 m reach) with a two-finger parallel-jaw gripper.

Run `python models/robot/make_arm_sdf.py` after changing a dimension; the SDF is committed, so nothing runs this at
import time. The inertias are those of the primitive shapes that draw each link (solid cylinders and boxes), so
the masses and the geometry agree.

Kinematics (zero configuration: the arm points straight up from its mount):
  j1 yaw (z) -> j2 shoulder pitch (y) -> 0.40 m upper arm -> j3 elbow pitch (y) -> 0.20 m forearm -> j4 roll (z)
  -> 0.18 m -> j5 wrist pitch (y) -> 0.08 m -> j6 flange roll (z) -> gripper; a spherical wrist, KUKA style.
The eye-in-hand camera's housing sits on the palm's -y side (the station's default wrist camera is placed just in
front of it, looking along the fingers). The tool-centre point frame `tcp` sits between the finger pads, 0.20 m beyond
the wrist centre. It is turned so that
the gripper pointing straight down, fingers closing along world y, reads as the identity (roll-pitch-yaw 0, 0, 0):
the state's roll and pitch then stay far from the +-pi wrap in the usual top-down work.
"""

from __future__ import annotations

from pathlib import Path

# Colours (RGBA): Dobot-like white links, dark joint housings, a blue accent ring, orange finger pads.
# The accent rings stop 1 mm short of their link's faces: coplanar faces z-fight in VTK, and then two contexts of
# one diagram rendered a few pixels differently.
WHITE = "0.92 0.92 0.90 1"
DARK = "0.18 0.19 0.21 1"
BLUE = "0.10 0.35 0.80 1"
ORANGE = "0.95 0.45 0.10 1"
GREY = "0.45 0.47 0.50 1"

# Joint torque limits (N m). The arms are gravity-compensated, so these bound what the PD can add on top: they cap
# the force with which a target pushed into the table presses on it, like a cobot's own force limit.
EFFORT = (60.0, 60.0, 40.0, 15.0, 15.0, 10.0)

FINGER_OPEN = 0.045  # per finger, metres from the gripper's centre plane to the pad's inner face
FINGER_MIN = 0.001


def cylinder_inertia(m: float, r: float, length: float) -> tuple[float, float, float]:
    """Principal moments (ixx, iyy, izz) of a solid cylinder along z."""
    i_side = m * (3 * r * r + length * length) / 12.0
    return i_side, i_side, 0.5 * m * r * r


def box_inertia(m: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    return m * (y * y + z * z) / 12.0, m * (x * x + z * z) / 12.0, m * (x * x + y * y) / 12.0


def inertial(m: float, com_z: float, moments: tuple[float, float, float], com_x: float = 0.0) -> str:
    ixx, iyy, izz = moments
    return f"""
      <inertial>
        <pose>{com_x} 0 {com_z} 0 0 0</pose>
        <mass>{m}</mass>
        <inertia><ixx>{ixx:.6g}</ixx><iyy>{iyy:.6g}</iyy><izz>{izz:.6g}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>"""


def cyl_visual(name: str, r: float, length: float, pose: str, color: str) -> str:
    return f"""
      <visual name="{name}">
        <pose>{pose}</pose>
        <geometry><cylinder><radius>{r}</radius><length>{length}</length></cylinder></geometry>
        <material><diffuse>{color}</diffuse></material>
      </visual>"""


def box_visual(name: str, size: tuple[float, float, float], pose: str, color: str) -> str:
    return f"""
      <visual name="{name}">
        <pose>{pose}</pose>
        <geometry><box><size>{size[0]} {size[1]} {size[2]}</size></box></geometry>
        <material><diffuse>{color}</diffuse></material>
      </visual>"""


def box_collision(name: str, size: tuple[float, float, float], pose: str, mu: float) -> str:
    return f"""
      <collision name="{name}">
        <pose>{pose}</pose>
        <geometry><box><size>{size[0]} {size[1]} {size[2]}</size></box></geometry>
        <drake:proximity_properties>
          <drake:mu_dynamic>{mu}</drake:mu_dynamic>
          <drake:mu_static>{mu}</drake:mu_static>
          <drake:hunt_crossley_dissipation>3.0</drake:hunt_crossley_dissipation>
        </drake:proximity_properties>
      </collision>"""


def _proximity(mu: float) -> str:
    return f"""
        <drake:proximity_properties>
          <drake:mu_dynamic>{mu}</drake:mu_dynamic>
          <drake:mu_static>{mu}</drake:mu_static>
          <drake:hunt_crossley_dissipation>3.0</drake:hunt_crossley_dissipation>
        </drake:proximity_properties>"""


# The arm links collide through capsules (smooth, convex, cheap for the point contact the station uses: the plant's
# "hydroelastic_with_fallback" model falls back to point contact, since no geometry here is hydroelastic) fitted to
# the visual cylinders: a capsule of radius r and cylinder length L - 2 r spans the same L along its axis. Links
# shorter than their diameter (the base, the shoulder's body, the wrist's stubs) keep a cylinder.
LINK_MU = 0.5


def capsule_collision(name: str, r: float, length: float, pose: str, mu: float = LINK_MU) -> str:
    """A capsule covering the cylinder (r, length) at `pose`: its straight part is length - 2 r long."""
    straight = length - 2 * r
    if straight < 0:
        raise ValueError(f"{name}: a {length} m cylinder is shorter than its diameter; use cyl_collision")
    return f"""
      <collision name="{name}">
        <pose>{pose}</pose>
        <geometry><capsule><radius>{r}</radius><length>{straight:.6g}</length></capsule></geometry>{_proximity(mu)}
      </collision>"""


def cyl_collision(name: str, r: float, length: float, pose: str, mu: float = LINK_MU) -> str:
    return f"""
      <collision name="{name}">
        <pose>{pose}</pose>
        <geometry><cylinder><radius>{r}</radius><length>{length}</length></cylinder></geometry>{_proximity(mu)}
      </collision>"""


# Pairs of the arm's own links that never collide with each other. Drake already filters the links a joint
# connects (and bodies welded together, e.g. the base onto the torso); these groups add the near neighbours whose
# capsules meet at the joints: the base, shoulder and upper arm around the shoulder's pitch housing, and the
# spherical wrist (wrist1..wrist3 and the hand, whose housings and flange sit within a few cm of each other when
# j5 bends). The gripper and its fingers keep colliding with the forearm and upper arm, and the fingers with each
# other, as before.
COLLISION_FILTER_GROUPS = """
    <drake:collision_filter_group name="shoulder_links">
      <drake:member>base</drake:member>
      <drake:member>shoulder</drake:member>
      <drake:member>upper_arm</drake:member>
      <drake:ignored_collision_filter_group>shoulder_links</drake:ignored_collision_filter_group>
    </drake:collision_filter_group>
    <drake:collision_filter_group name="wrist_links">
      <drake:member>wrist1</drake:member>
      <drake:member>wrist2</drake:member>
      <drake:member>wrist3</drake:member>
      <drake:ignored_collision_filter_group>wrist_links</drake:ignored_collision_filter_group>
    </drake:collision_filter_group>
    <drake:collision_filter_group name="hand_links">
      <drake:member>gripper</drake:member>
      <drake:member>left_finger</drake:member>
      <drake:member>right_finger</drake:member>
      <drake:ignored_collision_filter_group>wrist_links</drake:ignored_collision_filter_group>
    </drake:collision_filter_group>"""


# The housing of a pitch joint: a dark cylinder lying along y.
def pitch_housing(name: str, r: float, length: float, z: float) -> str:
    return cyl_visual(name, r, length, f"0 0 {z} 1.5708 0 0", DARK)


def pitch_housing_collision(name: str, r: float, length: float, z: float) -> str:
    return capsule_collision(name, r, length, f"0 0 {z} 1.5708 0 0")


def revolute(name: str, parent: str, child: str, axis: str, lower: float, upper: float, effort: float,
             velocity: float, kp: float, kd: float) -> str:
    return f"""
    <joint name="{name}" type="revolute">
      <parent>{parent}</parent>
      <child>{child}</child>
      <axis>
        <xyz>{axis}</xyz>
        <limit><lower>{lower}</lower><upper>{upper}</upper>
          <effort>{effort}</effort><velocity>{velocity}</velocity></limit>
        <dynamics><damping>0.5</damping></dynamics>
      </axis>
      <drake:controller_gains p="{kp}" d="{kd}"/>
    </joint>"""


def sphere_collision(name: str, r: float, pose: str, mu: float) -> str:
    return f"""
      <collision name="{name}">
        <pose>{pose}</pose>
        <geometry><sphere><radius>{r}</radius></sphere></geometry>
        <drake:proximity_properties>
          <drake:mu_dynamic>{mu}</drake:mu_dynamic>
          <drake:mu_static>{mu}</drake:mu_static>
          <drake:hunt_crossley_dissipation>3.0</drake:hunt_crossley_dissipation>
        </drake:proximity_properties>
      </collision>"""


PAD_SPHERE_RADIUS = 0.005
PAD_PROTRUSION = 0.001  # how far the pad spheres stand proud of the finger's inner face


def pad_spheres(sign: int) -> str:
    # Point contact between two boxes yields one contact point, about which a pinched block spins freely; a 2x3
    # grid of small spheres on the inner face gives several points, so the grip resists torques like a real pad.
    cx = sign * (PAD_SPHERE_RADIUS - PAD_PROTRUSION)
    out = []
    for i, y in enumerate((-0.01, 0.01)):
        for j, z in enumerate((0.022, 0.040, 0.058)):
            out.append(sphere_collision(f"pad_{i}{j}", PAD_SPHERE_RADIUS, f"{cx} {y} {z} 0 0 0", 1.0))
    return "".join(out)


def finger(side: str, sign: int) -> str:
    # The finger's frame sits on the gripper's centre plane; q is the gap from that plane to the pad's inner face.
    t, w, h = 0.012, 0.03, 0.065
    pad = (0.004, 0.028, 0.045)
    m = 0.05
    cx = sign * t / 2
    return f"""
    <link name="{side}_finger">
      <pose relative_to="gripper">0 0 0.05 0 0 0</pose>{inertial(m, h / 2, box_inertia(m, t, w, h), com_x=cx)}
      {box_visual("finger", (t, w, h), f"{cx} 0 {h / 2} 0 0 0", GREY)}
      {box_visual("pad", pad, f"{sign * 0.0015} 0 {h - pad[2] / 2 - 0.002} 0 0 0", ORANGE)}
      {box_collision("finger_collision", (t, w, h), f"{cx} 0 {h / 2} 0 0 0", 1.0)}{pad_spheres(sign)}
    </link>
    <joint name="{side}_finger_joint" type="prismatic">
      <parent>gripper</parent>
      <child>{side}_finger</child>
      <axis>
        <xyz>{sign} 0 0</xyz>
        <limit><lower>{FINGER_MIN}</lower><upper>{FINGER_OPEN + 0.005}</upper>
          <effort>40</effort><velocity>0.2</velocity></limit>
        <dynamics><damping>2.0</damping></dynamics>
      </axis>
      <drake:controller_gains p="1000" d="100"/>
    </joint>"""


def arm_sdf() -> str:
    links = []
    # name, parent, offset along the parent's z, mass, body cylinder (r, length), extra visuals
    links.append(f"""
    <link name="base">{inertial(2.0, 0.04, cylinder_inertia(2.0, 0.075, 0.08))}
      {cyl_visual("base", 0.075, 0.08, "0 0 0.04 0 0 0", DARK)}
      {cyl_visual("ring", 0.077, 0.010, "0 0 0.074 0 0 0", BLUE)}
      {cyl_collision("base_collision", 0.075, 0.08, "0 0 0.04 0 0 0")}
    </link>""")
    links.append(f"""
    <link name="shoulder">
      <pose relative_to="base">0 0 0.08 0 0 0</pose>{inertial(3.0, 0.07, cylinder_inertia(3.0, 0.065, 0.16))}
      {cyl_visual("body", 0.065, 0.14, "0 0 0.07 0 0 0", WHITE)}
      {pitch_housing("housing", 0.066, 0.16, 0.16)}
      {cyl_collision("body_collision", 0.065, 0.14, "0 0 0.07 0 0 0")}
      {pitch_housing_collision("housing_collision", 0.066, 0.16, 0.16)}
    </link>""")
    links.append(f"""
    <link name="upper_arm">
      <pose relative_to="shoulder">0 0 0.16 0 0 0</pose>{inertial(4.0, 0.2, cylinder_inertia(4.0, 0.05, 0.40))}
      {cyl_visual("body", 0.05, 0.40, "0 0 0.2 0 0 0", WHITE)}
      {pitch_housing("housing", 0.056, 0.14, 0.40)}
      {capsule_collision("body_collision", 0.05, 0.40, "0 0 0.2 0 0 0")}
      {pitch_housing_collision("housing_collision", 0.056, 0.14, 0.40)}
    </link>""")
    links.append(f"""
    <link name="forearm">
      <pose relative_to="upper_arm">0 0 0.40 0 0 0</pose>{inertial(2.0, 0.1, cylinder_inertia(2.0, 0.04, 0.20))}
      {cyl_visual("body", 0.04, 0.20, "0 0 0.1 0 0 0", WHITE)}
      {capsule_collision("body_collision", 0.04, 0.20, "0 0 0.1 0 0 0")}
    </link>""")
    links.append(f"""
    <link name="wrist1">
      <pose relative_to="forearm">0 0 0.20 0 0 0</pose>{inertial(1.5, 0.09, cylinder_inertia(1.5, 0.04, 0.18))}
      {cyl_visual("body", 0.04, 0.16, "0 0 0.08 0 0 0", WHITE)}
      {cyl_visual("ring", 0.042, 0.010, "0 0 0.007 0 0 0", BLUE)}
      {pitch_housing("housing", 0.045, 0.10, 0.18)}
      {capsule_collision("body_collision", 0.04, 0.16, "0 0 0.08 0 0 0")}
      {pitch_housing_collision("housing_collision", 0.045, 0.10, 0.18)}
    </link>""")
    links.append(f"""
    <link name="wrist2">
      <pose relative_to="wrist1">0 0 0.18 0 0 0</pose>{inertial(1.0, 0.04, cylinder_inertia(1.0, 0.04, 0.08))}
      {cyl_visual("body", 0.038, 0.06, "0 0 0.05 0 0 0", WHITE)}
      {cyl_collision("body_collision", 0.038, 0.06, "0 0 0.05 0 0 0")}
    </link>""")
    links.append(f"""
    <link name="wrist3">
      <pose relative_to="wrist2">0 0 0.08 0 0 0</pose>{inertial(0.3, 0.015, cylinder_inertia(0.3, 0.04, 0.03))}
      {cyl_visual("flange", 0.04, 0.03, "0 0 0.015 0 0 0", DARK)}
      {cyl_collision("flange_collision", 0.04, 0.03, "0 0 0.015 0 0 0")}
    </link>""")
    palm = (0.14, 0.05, 0.05)
    links.append(f"""
    <link name="gripper">
      <pose relative_to="wrist3">0 0 0.03 0 0 0</pose>{inertial(0.6, 0.025, box_inertia(0.6, *palm))}
      {box_visual("palm", palm, "0 0 0.025 0 0 0", DARK)}
      {box_visual("stripe", (0.142, 0.052, 0.01), "0 0 0.01 0 0 0", BLUE)}
      {box_visual("wrist_camera", (0.036, 0.022, 0.03), "0 -0.037 0.039 0 0 0", DARK)}
      {cyl_visual("wrist_camera_lens", 0.007, 0.004, "0 -0.049 0.046 1.5708 0 0", BLUE)}
      {box_collision("palm_collision", palm, "0 0 0.025 0 0 0", 0.5)}
    </link>
    <frame name="tcp" attached_to="gripper">
      <pose relative_to="gripper">0 0 0.09 3.141592653589793 0 1.5707963267948966</pose>
    </frame>""")

    joints = [
        revolute("j1", "base", "shoulder", "0 0 1", -3.05, 3.05, EFFORT[0], 3.14, 2000, 120),
        revolute("j2", "shoulder", "upper_arm", "0 1 0", -2.3, 2.3, EFFORT[1], 3.14, 3000, 150),
        revolute("j3", "upper_arm", "forearm", "0 1 0", -2.7, 2.7, EFFORT[2], 3.14, 1500, 80),
        revolute("j4", "forearm", "wrist1", "0 0 1", -3.05, 3.05, EFFORT[3], 3.9, 300, 12),
        revolute("j5", "wrist1", "wrist2", "0 1 0", -2.4, 2.4, EFFORT[4], 3.9, 300, 12),
        revolute("j6", "wrist2", "wrist3", "0 0 1", -3.05, 3.05, EFFORT[5], 3.9, 100, 4),
    ]
    weld = """
    <joint name="gripper_weld" type="fixed">
      <parent>wrist3</parent>
      <child>gripper</child>
    </joint>"""
    body = ("".join(links) + "".join(joints) + weld + finger("left", 1) + finger("right", -1)
            + COLLISION_FILTER_GROUPS)
    return f"""<?xml version="1.0"?>
<!-- Generated by make_arm_sdf.py; edit that file, not this one. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="arm">{body}
  </model>
</sdf>
"""


if __name__ == "__main__":
    out = Path(__file__).with_name("arm.sdf")
    out.write_text(arm_sdf())
    print(f"wrote {out}")
