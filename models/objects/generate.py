"""Writes the scene-object SDFormat files in this folder (blocks, bowls, button panels, target squares).

The files are committed; rerun this script after changing a dimension or colour here:
`python models/objects/generate.py`. Every body gets the inertia of its real shape at a light density and
friction mu = 1, so that the scripted experts grasp the objects the way a parallel gripper would.

The colour and shape names here are the ones `rover_drake/tasks/catalog.py` splits into seen and unseen sets
(that module must agree with this one; `tests/tasks/test_catalog.py` checks that every file it names exists).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

# name -> RGB. Seen and unseen splits live in rover_drake/tasks/catalog.py.
COLORS = {
    "red": (0.85, 0.10, 0.10),
    "green": (0.10, 0.65, 0.20),
    "blue": (0.10, 0.25, 0.85),
    "yellow": (0.95, 0.85, 0.10),
    "orange": (1.00, 0.50, 0.00),
    "purple": (0.55, 0.20, 0.75),
    "cyan": (0.10, 0.80, 0.85),
}

DENSITY_BLOCK = 600.0  # kg/m^3, light wood
DENSITY_PLASTIC = 1000.0  # kg/m^3, bowls and buttons
MU = 1.0
# Point contact: without dissipation Drake's "lagged" solver lets a resting light box creep into the table; this
# stiffness and Hunt-Crossley dissipation keep a resting block within 0.5 mm of its rest pose.
POINT_STIFFNESS = 1.0e4  # N/m
DISSIPATION = 10.0  # s/m

# Block shapes: (kind, dimensions). Box dims are full sizes (x, y, z); the cuboid's narrow side is x.
BLOCK_SHAPES = {
    "cube": ("box", (0.04, 0.04, 0.04)),
    "cuboid": ("box", (0.03, 0.05, 0.04)),
    "cylinder": ("cylinder", (0.018, 0.045)),  # radius, height
    "hex_prism": ("hex", (0.02, 0.04)),  # circumradius, height
}

# Bowls: a disk with a ring of vertical wall plates (a regular polygon). The small bowl is grasped across two
# opposite flats (6.4 cm, inside the gripper's 9 cm opening) and nests in the large one, whose inner radius leaves
# room for the fingers around it.
BOWLS = {
    "small": {"plate_radius": 0.0295, "thickness": 0.005, "bottom": 0.005, "wall_height": 0.030, "segments": 12},
    "large": {"plate_radius": 0.0605, "thickness": 0.005, "bottom": 0.006, "wall_height": 0.035, "segments": 16},
}

# Button panel: a fixed housing with one spring-loaded button on a prismatic joint (axis +z).
PANEL = {
    "base_size": (0.10, 0.08, 0.04),
    "button_radius": 0.016,
    "button_height": 0.02,
    "button_protrusion": 0.012,  # button top above the housing top, at rest
    "travel": 0.012,  # joint range [-travel, 0]
    "stiffness": 150.0,  # N/m
    "preload": 0.004,  # spring reference above the upper limit, so the button rests at 0
    "damping": 2.0,  # N s/m
}

TARGET_SIZE = 0.09  # target squares on the table, m (visual only)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _inertial(mass: float, inertia: np.ndarray, com=(0.0, 0.0, 0.0)) -> str:
    I = inertia
    return (
        f"<inertial><pose>{_fmt(com)} 0 0 0</pose><mass>{mass:.6g}</mass><inertia>"
        f"<ixx>{I[0, 0]:.6g}</ixx><iyy>{I[1, 1]:.6g}</iyy><izz>{I[2, 2]:.6g}</izz>"
        f"<ixy>{I[0, 1]:.6g}</ixy><ixz>{I[0, 2]:.6g}</ixz><iyz>{I[1, 2]:.6g}</iyz></inertia></inertial>"
    )


def _box_inertia(m: float, size) -> np.ndarray:
    a, b, c = size
    return np.diag([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12])


def _cyl_inertia(m: float, r: float, h: float) -> np.ndarray:
    return np.diag([m * (3 * r * r + h * h) / 12, m * (3 * r * r + h * h) / 12, m * r * r / 2])


def _hex_inertia(m: float, R: float, h: float) -> np.ndarray:
    # Regular hexagonal prism, circumradius R: Izz = 5/12 m R^2, Ixx = Iyy = m (5 R^2 / 24 + h^2 / 12).
    return np.diag([m * (5 * R * R / 24 + h * h / 12), m * (5 * R * R / 24 + h * h / 12), m * 5 * R * R / 12])


def _rot(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _proximity() -> str:
    return (
        "<drake:proximity_properties>"
        f"<drake:mu_dynamic>{MU}</drake:mu_dynamic><drake:mu_static>{MU}</drake:mu_static>"
        f"<drake:point_contact_stiffness>{POINT_STIFFNESS:g}</drake:point_contact_stiffness>"
        f"<drake:hunt_crossley_dissipation>{DISSIPATION:g}</drake:hunt_crossley_dissipation>"
        "</drake:proximity_properties>"
    )


def _material(rgb) -> str:
    return f"<material><diffuse>{_fmt(rgb)} 1</diffuse></material>"


def _geom_box(size) -> str:
    return f"<geometry><box><size>{_fmt(size)}</size></box></geometry>"


def _geom_cyl(r, h) -> str:
    return f"<geometry><cylinder><radius>{r:.6g}</radius><length>{h:.6g}</length></cylinder></geometry>"


def _shape_pair(name: str, pose, geom: str, rgb) -> str:
    """A collision and a visual with the same geometry and pose."""
    p = f"<pose>{_fmt(pose)}</pose>"
    return (
        f'<collision name="{name}">{p}{geom}{_proximity()}</collision>'
        f'<visual name="{name}_visual">{p}{geom}{_material(rgb)}</visual>'
    )


def _feet(radius: float, z_bottom: float, n: int = 8, r: float = 0.002) -> str:
    """Small collision spheres on the rim of a flat round bottom. A lone cylinder face on the table gets one
    point contact, which lets it wobble on its rim for ever; the feet give the rim several contacts that damp it."""
    out = []
    for k in range(n):
        a = 2 * math.pi * k / n
        pose = (((radius - r) * math.cos(a)), ((radius - r) * math.sin(a)), z_bottom + r, 0, 0, 0)
        out.append(f'<collision name="foot_{k}"><pose>{_fmt(pose)}</pose><geometry><sphere><radius>{r:g}</radius>'
                   f"</sphere></geometry>{_proximity()}</collision>")
    return "".join(out)


def _sdf(model: str, body: str) -> str:
    return (
        '<?xml version="1.0"?>\n'
        '<!-- Generated by models/objects/generate.py; edit that script, not this file. -->\n'
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n'
        f'<model name="{model}">\n{body}\n</model>\n</sdf>\n'
    )


def write_hex_mesh(path: Path, R: float, h: float) -> None:
    """A closed hexagonal prism, origin at its centre, as an OBJ (Drake uses its convex hull for contact)."""
    lines = ["# hexagonal prism, generated by generate.py"]
    for z in (-h / 2, h / 2):
        for k in range(6):
            a = math.pi / 6 + k * math.pi / 3  # corners on +-y, flats facing +-x (grasp width 2 R cos 30)
            lines.append(f"v {R * math.cos(a):.6f} {R * math.sin(a):.6f} {z:.6f}")
    faces = ["f 6 5 4 3 2 1", "f 7 8 9 10 11 12"]
    for k in range(6):
        a, b = k + 1, (k + 1) % 6 + 1
        faces.append(f"f {a} {b} {b + 6} {a + 6}")
    path.write_text("\n".join(lines + faces) + "\n")


def block_sdf(shape: str, color: str) -> str:
    kind, dims = BLOCK_SHAPES[shape]
    rgb = COLORS[color]
    feet = ""
    if kind == "box":
        m = DENSITY_BLOCK * dims[0] * dims[1] * dims[2]
        inertia, geom = _box_inertia(m, dims), _geom_box(dims)
    elif kind == "cylinder":
        r, h = dims
        m = DENSITY_BLOCK * math.pi * r * r * h
        inertia, geom = _cyl_inertia(m, r, h), _geom_cyl(r, h)
        feet = _feet(r, -h / 2)
    else:
        R, h = dims
        m = DENSITY_BLOCK * 1.5 * math.sqrt(3) * R * R * h
        inertia = _hex_inertia(m, R, h)
        mesh = "<mesh><uri>hex_prism.obj</uri><drake:declare_convex/></mesh>"
        geom = f"<geometry>{mesh}</geometry>"
    shape_xml = _shape_pair("shape", (0, 0, 0, 0, 0, 0), geom, rgb)
    body = f'<link name="body">{_inertial(m, inertia)}{shape_xml}{feet}</link>'
    return _sdf(f"{shape}_{color}", body)


def bowl_geometry(size: str) -> list[tuple[tuple, tuple]]:
    """(pose xyzrpy, (kind, dims)) of every part of a bowl, in the bowl frame (origin at the bottom centre)."""
    b = BOWLS[size]
    rc, t, z0, H, n = b["plate_radius"], b["thickness"], b["bottom"], b["wall_height"], b["segments"]
    # The plates meet at the polygon's outer corners (a little overlap), so the wall has no gaps.
    width = 2 * (rc + t / 2) * math.tan(math.pi / n) + 0.001
    parts = [((0, 0, z0 / 2, 0, 0, 0), ("cyl", (rc, z0)))]
    for k in range(n):
        phi = 2 * math.pi * k / n  # plate k faces direction phi: flats at yaw multiples of 2 pi / n
        parts.append(((rc * math.cos(phi), rc * math.sin(phi), z0 + H / 2, 0.0, 0.0, phi), ("box", (t, width, H))))
    return parts


def _composite_inertia(parts) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia about it for (pose, mass, inertia-about-own-com) parts."""
    mass = sum(m for _, m, _ in parts)
    com = sum(m * np.array(p[:3]) for p, m, _ in parts) / mass
    I = np.zeros((3, 3))
    for p, m, Ic in parts:
        R = _rot(p[3:])
        d = np.array(p[:3]) - com
        I += R @ Ic @ R.T + m * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, I


def bowl_sdf(size: str, color: str) -> str:
    rgb = COLORS[color]
    parts, shapes = [], []
    for i, (pose, (kind, dims)) in enumerate(bowl_geometry(size)):
        if kind == "cyl":
            r, h = dims
            m = DENSITY_PLASTIC * math.pi * r * r * h
            parts.append((pose, m, _cyl_inertia(m, r, h)))
            shapes.append(_shape_pair("bottom", pose, _geom_cyl(r, h), rgb) + _feet(r, 0.0, n=12))
        else:
            m = DENSITY_PLASTIC * dims[0] * dims[1] * dims[2]
            parts.append((pose, m, _box_inertia(m, dims)))
            shapes.append(_shape_pair(f"wall_{i:02d}", pose, _geom_box(dims), rgb))
    mass, com, I = _composite_inertia(parts)
    body = f'<link name="body">{_inertial(mass, I, com)}{"".join(shapes)}</link>'
    return _sdf(f"bowl_{size}_{color}", body)


def panel_sdf(color: str) -> str:
    p = PANEL
    sx, sy, sz = p["base_size"]
    grey = (0.35, 0.35, 0.38)
    base_m = DENSITY_PLASTIC * sx * sy * sz
    r, h = p["button_radius"], p["button_height"]
    btn_m = DENSITY_PLASTIC * math.pi * r * r * h
    # Button link frame at the housing top centre; at q = 0 its top is `button_protrusion` above the housing.
    zc = p["button_protrusion"] - h / 2
    base = (
        f'<link name="base">{_inertial(base_m, _box_inertia(base_m, (sx, sy, sz)), (0, 0, sz / 2))}'
        f'{_shape_pair("housing", (0, 0, sz / 2, 0, 0, 0), _geom_box((sx, sy, sz)), grey)}</link>'
    )
    button = (
        f'<link name="button"><pose relative_to="base">0 0 {sz:.6g} 0 0 0</pose>'
        f'{_inertial(btn_m, _cyl_inertia(btn_m, r, h), (0, 0, zc))}'
        f'{_shape_pair("cap", (0, 0, zc, 0, 0, 0), _geom_cyl(r, h), COLORS[color])}</link>'
    )
    joint = (
        '<joint name="button_joint" type="prismatic"><parent>base</parent><child>button</child>'
        f'<axis><xyz>0 0 1</xyz><limit><lower>{-p["travel"]:.6g}</lower><upper>0</upper></limit>'
        f'<dynamics><damping>{p["damping"]:.6g}</damping><spring_stiffness>{p["stiffness"]:.6g}</spring_stiffness>'
        f'<spring_reference>{p["preload"]:.6g}</spring_reference></dynamics></axis></joint>'
    )
    return _sdf(f"button_panel_{color}", base + button + joint)


def target_sdf(color: str) -> str:
    s = TARGET_SIZE
    # Visual only (a painted square): it must not change how blocks rest on the table. Welded by the task.
    body = (
        f'<link name="body">{_inertial(0.01, _box_inertia(0.01, (s, s, 0.001)))}'
        f'<visual name="square"><pose>0 0 0.0005 0 0 0</pose>{_geom_box((s, s, 0.001))}'
        f"{_material(COLORS[color])}</visual></link>"
    )
    return _sdf(f"target_{color}", body)


def main() -> None:
    for sub in ("blocks", "bowls", "panels", "targets"):
        (HERE / sub).mkdir(exist_ok=True)
    write_hex_mesh(HERE / "blocks" / "hex_prism.obj", *BLOCK_SHAPES["hex_prism"][1])
    for color in COLORS:
        for shape in BLOCK_SHAPES:
            (HERE / "blocks" / f"{shape}_{color}.sdf").write_text(block_sdf(shape, color))
        for size in BOWLS:
            (HERE / "bowls" / f"bowl_{size}_{color}.sdf").write_text(bowl_sdf(size, color))
        (HERE / "panels" / f"button_panel_{color}.sdf").write_text(panel_sdf(color))
        (HERE / "targets" / f"target_{color}.sdf").write_text(target_sdf(color))


if __name__ == "__main__":
    main()
