"""Writes the SDFormat model files of this folder from the paper's Table I.

The files are committed; this script is how they were made, and
``tests/test_models.py`` checks that running it again reproduces them, so the
numbers below (Table I of the paper) are the single source of the geometry and
inertia. Run ``python models/generate_models.py`` after changing them.

Geometry (Section VII, Fig. 2 is missing from the paper; see docs/robots.md "Robot"):
x to the right, y forward, z up, origin at the centre between the shoulders.
Every body frame sits at the joint that moves it and is parallel to the world
frame at q = 0, with the arms hanging straight down. Joint axes, expressed in
the child body frame (= world at q = 0):

    right arm  q1 x  q2 y  q3 z | q4 x (elbow) | q5 z  q6 x  q7 y
    left arm   q8 x  q9 -y q10 -z | q11 x      | q12 -z q13 x q14 -y

The left arm is the mirror image of the right arm in the plane x = 0: a
rotation axis a mirrors to -P a with P = diag(-1, 1, 1), so x axes are kept and
y, z axes flip. Equal joint vectors then give mirrored hand poses.
"""

from __future__ import annotations

import math
import pathlib

HERE = pathlib.Path(__file__).resolve().parent

# Table I (lengths m, masses kg, inertias g m^2 -> kg m^2 below).
SHOULDER_HALF_WIDTH = 0.2
UPPER_ARM = dict(length=0.4, mass=7.0, inertia_g=(100.0, 100.0, 1.0))
LOWER_ARM = dict(length=0.4, mass=7.0, inertia_g=(100.0, 100.0, 1.0))
HAND = dict(length=0.1, mass=2.0, inertia_g=(8.0, 8.0, 8.0))
OBJECT = dict(length=0.4, mass=2.0, inertia_g=(8.0, 8.0, 8.0))
LINK_RADIUS = 0.03

RIGHT_AXES = ["1 0 0", "0 1 0", "0 0 1", "1 0 0", "0 0 1", "1 0 0", "0 1 0"]
LEFT_AXES = ["1 0 0", "0 -1 0", "0 0 -1", "1 0 0", "0 0 -1", "1 0 0", "0 -1 0"]


def _inertial(mass, inertia_g, com_z):
    ixx, iyy, izz = (1e-3 * v for v in inertia_g)
    return f"""      <inertial>
        <pose>0 0 {com_z:g} 0 0 0</pose>
        <mass>{mass:g}</mass>
        <inertia><ixx>{ixx:g}</ixx><iyy>{iyy:g}</iyy><izz>{izz:g}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>"""


def _massless():
    # Intermediate bodies of the spherical shoulder and wrist carry no mass:
    # Table I lumps all of it into the three links.
    return """      <inertial>
        <mass>0</mass>
        <inertia><ixx>0</ixx><iyy>0</iyy><izz>0</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>"""


def _cylinder_visual(name, length, color):
    return f"""      <visual name="{name}">
        <pose>0 0 {-length / 2:g} 0 0 0</pose>
        <geometry><cylinder><radius>{LINK_RADIUS:g}</radius><length>{length:g}</length></cylinder></geometry>
        <material><diffuse>{color}</diffuse></material>
      </visual>"""


def _link(name, pose, body):
    return f"""    <link name="{name}">
      <pose relative_to="{pose[0]}">{pose[1]}</pose>
{body}
    </link>"""


def _joint(name, parent, child, axis):
    return f"""    <joint name="{name}" type="revolute">
      <parent>{parent}</parent>
      <child>{child}</child>
      <axis><xyz>{axis}</xyz></axis>
    </joint>"""


def _arm(side, x, first_joint, axes, color):
    """One 7-DOF arm: spherical shoulder, elbow, spherical wrist, contact frame."""
    names = [f"q{first_joint + k}" for k in range(7)]
    links = [
        f"{side}_shoulder_link1",
        f"{side}_shoulder_link2",
        f"{side}_upper_arm",
        f"{side}_lower_arm",
        f"{side}_wrist_link1",
        f"{side}_wrist_link2",
        f"{side}_hand",
    ]
    ua, la, ha = UPPER_ARM["length"], LOWER_ARM["length"], HAND["length"]
    poses = [
        ("torso", f"{x:g} 0 0 0 0 0"),
        (links[0], "0 0 0 0 0 0"),
        (links[1], "0 0 0 0 0 0"),
        (links[2], f"0 0 {-ua:g} 0 0 0"),
        (links[3], f"0 0 {-la:g} 0 0 0"),
        (links[4], "0 0 0 0 0 0"),
        (links[5], "0 0 0 0 0 0"),
    ]
    bodies = [
        _massless(),
        _massless(),
        _inertial(UPPER_ARM["mass"], UPPER_ARM["inertia_g"], -ua / 2)
        + "\n" + _cylinder_visual("visual", ua, color),
        _inertial(LOWER_ARM["mass"], LOWER_ARM["inertia_g"], -la / 2)
        + "\n" + _cylinder_visual("visual", la, color),
        _massless(),
        _massless(),
        _inertial(HAND["mass"], HAND["inertia_g"], -ha / 2)
        + "\n" + _cylinder_visual("visual", ha, "0.2 0.2 0.2 1"),
    ]
    parents = ["torso"] + links[:-1]
    out = []
    for k in range(7):
        out.append(_link(links[k], poses[k], bodies[k]))
        out.append(_joint(names[k], parents[k], links[k], axes[k]))
    out.append(
        f"""    <frame name="{side}_contact" attached_to="{side}_hand">
      <pose relative_to="{side}_hand">0 0 {-ha:g} 0 0 0</pose>
    </frame>"""
    )
    return "\n".join(out)


def humanoid_sdf():
    torso = """    <link name="torso">
      <visual name="visual">
        <geometry><box><size>0.4 0.15 0.05</size></box></geometry>
        <material><diffuse>0.6 0.6 0.6 1</diffuse></material>
      </visual>
    </link>
    <joint name="torso_weld" type="fixed">
      <parent>world</parent>
      <child>torso</child>
    </joint>"""
    right = _arm("right", SHOULDER_HALF_WIDTH, 1, RIGHT_AXES, "0.8 0.3 0.3 1")
    left = _arm("left", -SHOULDER_HALF_WIDTH, 8, LEFT_AXES, "0.3 0.3 0.8 1")
    return f"""<?xml version="1.0"?>
<!-- Generated by models/generate_models.py from Table I; do not edit by hand. -->
<sdf version="1.9">
  <model name="humanoid">
{torso}
{right}
{left}
  </model>
</sdf>
"""


# The held objects' collision geometry (docs/contact.md "Contact with the environment"): the shape of
# the visual, rigid-hydroelastic, Coulomb friction OBJECT_FRICTION (Drake combines two
# geometries' coefficients as 2 m1 m2 / (m1 + m2): 0.5 against a 0.5 table). The robot's
# collisions with the object are filtered (diagrams/world/environment.py): it touches only the
# environment.
OBJECT_FRICTION = 0.5


def _object_collision(geometry, resolution_hint=None):
    # A rigid-hydroelastic sphere is tessellated: Drake needs its edge length.
    hint = ("" if resolution_hint is None else
            f"\n          <drake:mesh_resolution_hint>{resolution_hint:g}"
            "</drake:mesh_resolution_hint>")
    return f"""      <collision name="collision">
        <geometry>{geometry}</geometry>
        <drake:proximity_properties>
          <drake:rigid_hydroelastic/>{hint}
          <drake:mu_dynamic>{OBJECT_FRICTION:g}</drake:mu_dynamic>
          <drake:mu_static>{OBJECT_FRICTION:g}</drake:mu_static>
        </drake:proximity_properties>
      </collision>"""


def object_sdf():
    length = OBJECT["length"]
    return f"""<?xml version="1.0"?>
<!-- Generated by models/generate_models.py from Table I; do not edit by hand. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="object">
    <link name="object">
{_inertial(OBJECT["mass"], OBJECT["inertia_g"], 0.0)}
      <visual name="visual">
        <geometry><box><size>{length:g} 0.05 0.05</size></box></geometry>
        <material><diffuse>0.9 0.7 0.1 1</diffuse></material>
      </visual>
{_object_collision(f"<box><size>{length:g} 0.05 0.05</size></box>")}
    </link>
    <frame name="contact_1" attached_to="object">
      <pose relative_to="object">{length / 2:g} 0 0 0 0 0</pose>
    </frame>
    <frame name="contact_2" attached_to="object">
      <pose relative_to="object">{-length / 2:g} 0 0 0 0 0</pose>
    </frame>
  </model>
</sdf>
"""


# The three-finger hand (docs/robots.md "Beyond the paper: three fingers"; not in the paper): a palm
# fixed to the world, three fingers at 120 deg around the z axis, each a yaw joint then three
# flexion joints (4 DOF for a 3-D fingertip position: one redundant DOF per finger). Finger
# frames: x radially outward, y tangential, z up; +flexion tilts the finger outward. Initial
# posture (q2, q3, q4) = (0, -30, +30) deg puts the fingertips 0.04 m from the axis, on the
# equator of the sphere.
FINGER_BASE_RADIUS = 0.06
FINGER_ANGLES_DEG = (90.0, 210.0, 330.0)
FINGER_LINKS = [dict(name="proximal", length=0.05, mass=0.05),
                dict(name="middle", length=0.04, mass=0.04),
                dict(name="distal", length=0.03, mass=0.03)]
FINGER_RADIUS = 0.006
FINGER_INITIAL_DEG = (0.0, 0.0, -30.0, 30.0)
SPHERE = dict(radius=0.04, mass=0.3)


def _rod_inertia_g(mass, length):
    """Thin solid cylinder about its centre, g m^2: (transverse, transverse, long)."""
    t = mass * (3 * FINGER_RADIUS ** 2 + length ** 2) / 12.0
    return (1e3 * t, 1e3 * t, 1e3 * mass * FINGER_RADIUS ** 2 / 2.0)


def _finger(k, angle_deg):

    a = math.radians(angle_deg)
    x, y = FINGER_BASE_RADIUS * math.cos(a), FINGER_BASE_RADIUS * math.sin(a)
    f = f"f{k}"
    out = [f"""    <frame name="{f}_base" attached_to="palm">
      <pose relative_to="palm">{x:.9g} {y:.9g} 0 0 0 {a:.12g}</pose>
    </frame>""",
           _link(f"{f}_yaw", (f"{f}_base", "0 0 0 0 0 0"), _massless()),
           _joint(f"{f}_q1", "palm", f"{f}_yaw", "0 0 1")]
    parent, z = f"{f}_yaw", 0.0
    for j, link in enumerate(FINGER_LINKS):
        name = f"{f}_{link['name']}"
        body = (_inertial(link["mass"], _rod_inertia_g(link["mass"], link["length"]),
                          link["length"] / 2)
                + f"""
      <visual name="visual">
        <pose>0 0 {link['length'] / 2:g} 0 0 0</pose>
        <geometry><cylinder><radius>{FINGER_RADIUS:g}</radius><length>{link['length']:g}</length></cylinder></geometry>
        <material><diffuse>0.8 0.6 0.5 1</diffuse></material>
      </visual>""")
        out.append(_link(name, (parent, f"0 0 {z:g} 0 0 0"), body))
        out.append(_joint(f"{f}_q{j + 2}", parent, name, "0 1 0"))
        parent, z = name, link["length"]
    out.append(f"""    <frame name="{f}_tip" attached_to="{parent}">
      <pose relative_to="{parent}">0 0 {z:g} 0 0 0</pose>
    </frame>""")
    return "\n".join(out)


def three_finger_hand_sdf():
    palm = """    <link name="palm">
      <visual name="visual">
        <pose>0 0 -0.005 0 0 0</pose>
        <geometry><cylinder><radius>0.08</radius><length>0.01</length></cylinder></geometry>
        <material><diffuse>0.6 0.6 0.6 1</diffuse></material>
      </visual>
    </link>
    <joint name="palm_weld" type="fixed">
      <parent>world</parent>
      <child>palm</child>
    </joint>"""
    fingers = "\n".join(_finger(k + 1, a) for k, a in enumerate(FINGER_ANGLES_DEG))
    return f"""<?xml version="1.0"?>
<!-- Generated by models/generate_models.py (three-finger hand, docs/robots.md "Beyond the paper: three fingers"); do not edit by hand. -->
<sdf version="1.9">
  <model name="three_finger_hand">
{palm}
{fingers}
  </model>
</sdf>
"""


def sphere_sdf():

    r, m = SPHERE["radius"], SPHERE["mass"]
    i_g = 1e3 * 0.4 * m * r * r
    frames = []
    for k, a_deg in enumerate(FINGER_ANGLES_DEG):
        a = math.radians(a_deg)
        frames.append(f"""    <frame name="contact_{k + 1}" attached_to="object">
      <pose relative_to="object">{r * math.cos(a):.9g} {r * math.sin(a):.9g} 0 0 0 {a:.12g}</pose>
    </frame>""")
    frames = "\n".join(frames)
    return f"""<?xml version="1.0"?>
<!-- Generated by models/generate_models.py (three-finger grasp's sphere, docs/robots.md "Beyond the paper: three fingers"); do not edit by hand. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="object">
    <link name="object">
{_inertial(m, (i_g, i_g, i_g), 0.0)}
      <visual name="visual">
        <geometry><sphere><radius>{r:g}</radius></sphere></geometry>
        <material><diffuse>0.9 0.7 0.1 1</diffuse></material>
      </visual>
{_object_collision(f"<sphere><radius>{r:g}</radius></sphere>", resolution_hint=r / 4)}
    </link>
{frames}
  </model>
</sdf>
"""


def three_finger_object_height():
    """Height of the sphere's centre over the palm at the initial finger posture."""

    l1, l2, l3 = (link["length"] for link in FINGER_LINKS)
    q3 = math.radians(FINGER_INITIAL_DEG[2])
    return l1 + l2 * math.cos(q3) + l3


# The box the two Franka Panda arms hold (scenarios/panda.yaml; not in the paper): 0.1 x 0.3
# x 0.1 m, 1.5 kg, long axis along its y. Contact frames at the centres of the two end
# faces, z pointing into the box (the Panda's panda_hand_tcp frame, z along the approach,
# coincides with them in the initial state): contact_1 (right hand) at -y, contact_2 (left
# hand) at +y.
BOX = {"size": (0.1, 0.3, 0.1), "mass": 1.5}


def box_sdf():
    a, b, c = BOX["size"]
    m = BOX["mass"]
    ixx, iyy, izz = (m / 12 * (b * b + c * c), m / 12 * (a * a + c * c),
                     m / 12 * (a * a + b * b))
    half = b / 2
    return f"""<?xml version="1.0"?>
<!-- Generated by models/generate_models.py (the Panda pair's box, scenarios/panda.yaml); do not edit by hand. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="object">
    <link name="object">
      <inertial>
        <mass>{m:g}</mass>
        <inertia><ixx>{ixx:.6g}</ixx><iyy>{iyy:.6g}</iyy><izz>{izz:.6g}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <visual name="visual">
        <geometry><box><size>{a:g} {b:g} {c:g}</size></box></geometry>
        <material><diffuse>0.2 0.5 0.8 1</diffuse></material>
      </visual>
{_object_collision(f"<box><size>{a:g} {b:g} {c:g}</size></box>")}
    </link>
    <frame name="contact_1" attached_to="object">
      <pose relative_to="object">0 {-half:g} 0 {-math.pi / 2!r} 0 0</pose>
    </frame>
    <frame name="contact_2" attached_to="object">
      <pose relative_to="object">0 {half:g} 0 {math.pi / 2!r} 0 0</pose>
    </frame>
  </model>
</sdf>
"""


FILES = {
    "humanoid_two_arm.sdf": humanoid_sdf,
    "object_bar.sdf": object_sdf,
    "three_finger_hand.sdf": three_finger_hand_sdf,
    "object_sphere.sdf": sphere_sdf,
    "object_box.sdf": box_sdf,
}


def main():
    for name, make in FILES.items():
        (HERE / name).write_text(make())
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main()
