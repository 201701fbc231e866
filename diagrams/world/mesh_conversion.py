"""Converting a robot's meshes to .obj files Drake 1.51 loads (diagrams/world/model_files.py
decides which meshes and rewrites the model file; this module converts one mesh).

Each mesh is read with trimesh (pycollada for .dae), optionally decimated to a face budget
with fast-simplification, given per-corner normals with creases at sharp edges, and written
as .obj with one diffuse color per material in a .mtl beside it; every file atomically.
trimesh, pycollada and fast-simplification come with the optional extra `robots`; they are
imported only when a mesh needs converting.
"""

import hashlib
import importlib
import pathlib
import re

import numpy as np

from diagrams.files import write_text_atomic

# Mesh formats Drake 1.51's parsers and geometry engines read; any other is converted.
DRAKE_MESH_SUFFIXES = frozenset({".obj", ".gltf", ".glb", ".vtk"})
ROBOTS_EXTRA_HINT = 'install the robots extra: pip install -e ".[robots]"'
# Part of every cache key: bump it when the conversion changes, so old results are redone.
CONVERSION_VERSION = 1
# Neighbouring faces that meet at a sharper angle than this are shaded with a crease.
_CREASE_ANGLE_RAD = np.radians(35.0)


def _require(module: str, package: str):
    """Imports a module of the robots extra, or says which extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ModuleNotFoundError(
            f"converting meshes needs {package}, which is not installed; {ROBOTS_EXTRA_HINT}"
        ) from None


def needs_conversion(path: pathlib.Path) -> bool:
    return path.suffix.lower() not in DRAKE_MESH_SUFFIXES


def _collada_scale(path: pathlib.Path) -> float:
    """The unit scale a .dae's <asset><unit meter=...> asks for, which trimesh leaves
    unapplied. ROS tools (RViz) apply it and ignore <up_axis>, so the URDF expects that."""
    head = path.read_bytes()[:20000].decode("utf-8", "replace")
    asset = re.search(r"<asset>(.*?)</asset>", head, re.S)
    m = re.search(r"<unit\b[^>]*\bmeter\s*=\s*[\"']([^\"']+)", asset.group(1) if asset else "")
    try:
        return float(m.group(1)) if m else 1.0
    except ValueError:
        return 1.0


def _color_of(geometry) -> tuple[float, float, float, float]:
    """One diffuse RGBA in [0, 1] for a trimesh geometry: its material's color, else the
    mean of its face colors, else light grey."""
    visual = getattr(geometry, "visual", None)
    rgba = None
    material = getattr(visual, "material", None)
    if material is not None:
        for attr in ("baseColorFactor", "diffuse", "main_color"):
            value = getattr(material, attr, None)
            if value is not None:
                rgba = np.asarray(value, dtype=float)
                break
    elif getattr(visual, "kind", None) in ("face", "vertex"):
        rgba = np.asarray(visual.face_colors, dtype=float).mean(axis=0)
    if rgba is None or rgba.size < 3:
        return (0.8, 0.8, 0.8, 1.0)
    rgba = rgba / 255.0 if rgba.max() > 1.0 else rgba
    rgba = np.append(rgba[:4], [1.0] * (4 - min(rgba.size, 4)))
    return tuple(float(round(c, 3)) for c in rgba)


def _load_parts(path: pathlib.Path) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    """A mesh file as (vertices, faces, rgba) parts in the file's frame, one part per
    color: the parts of a .dae scene sharing a material are merged."""
    trimesh = _require("trimesh", "trimesh")
    suffix = path.suffix.lower()
    if suffix == ".dae":
        _require("collada", "pycollada")
    try:
        loaded = trimesh.load(str(path), force=None, process=False)
    except Exception as e:  # trimesh raises many kinds; one line names the file
        raise ValueError(f"cannot read mesh {path}: {type(e).__name__}: {e}") from None
    if isinstance(loaded, trimesh.Scene):
        geometries = loaded.dump(concatenate=False)
    else:
        geometries = [loaded]
    scale = _collada_scale(path) if suffix == ".dae" else 1.0
    by_color: dict[tuple, list] = {}
    for g in geometries:
        if not hasattr(g, "faces") or len(g.faces) == 0:
            continue  # points, paths
        verts = scale * np.asarray(g.vertices, dtype=float)
        by_color.setdefault(_color_of(g), []).append((verts, np.asarray(g.faces)))
    if not by_color:
        raise ValueError(f"cannot convert mesh {path}: it holds no triangles")
    parts = []
    for rgba, pieces in by_color.items():
        offsets = np.cumsum([0] + [len(v) for v, _ in pieces[:-1]])
        verts = np.vstack([v for v, _ in pieces])
        faces = np.vstack([f + o for (_, f), o in zip(pieces, offsets)])
        mesh = trimesh.Trimesh(verts, faces, process=True)  # merges repeated vertices
        mesh.update_faces(mesh.nondegenerate_faces())
        mesh.remove_unreferenced_vertices()
        parts.append((np.asarray(mesh.vertices), np.asarray(mesh.faces), rgba))
    return parts


def _decimate(parts, face_budget: int):
    """Quadric decimation (fast-simplification) of each part to its share of
    `face_budget` faces, in proportion to its face count; small parts stay as they are."""
    simplify = _require("fast_simplification", "fast-simplification").simplify
    total = sum(len(f) for _, f, _ in parts)
    if total <= face_budget:
        return parts
    out = []
    for verts, faces, rgba in parts:
        target = max(24, int(round(face_budget * len(faces) / total)))
        if len(faces) > target:
            verts, faces = simplify(
                verts.astype(np.float64), faces.astype(np.int64), target_count=target
            )
        if len(faces):
            out.append((np.asarray(verts), np.asarray(faces), rgba))
    return out


def _corner_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A normal per face corner (F x 3 x 3): the area-weighted mean of the normals of the
    faces around the corner's vertex that meet the corner's face at less than the crease
    angle, so curved surfaces shade smoothly and CAD edges stay sharp."""
    tri = verts[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # |cross| = 2 area
    area2 = np.linalg.norm(cross, axis=1)
    unit = cross / np.where(area2 > 0, area2, 1.0)[:, None]
    corner_vertex = faces.ravel()
    corner_face = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(corner_vertex, kind="stable")
    sorted_vertex = corner_vertex[order]
    starts = np.flatnonzero(np.r_[True, sorted_vertex[1:] != sorted_vertex[:-1]])
    sizes = np.diff(np.r_[starts, len(order)])
    group_of_sorted = np.repeat(np.arange(len(starts)), sizes)
    # every (corner, other corner at the same vertex) pair
    reps = sizes[group_of_sorted]
    first = np.repeat(order, reps)
    within = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
    second = order[np.repeat(starts[group_of_sorted], reps) + within]
    f_a, f_b = corner_face[first], corner_face[second]
    keep = np.einsum("ij,ij->i", unit[f_a], unit[f_b]) >= np.cos(_CREASE_ANGLE_RAD)
    normals = np.zeros((len(corner_vertex), 3))
    np.add.at(normals, first[keep], cross[f_b[keep]])  # cross carries the area weight
    length = np.linalg.norm(normals, axis=1)
    fallback = unit[corner_face]
    normals = np.where(length[:, None] > 0, normals / np.where(length > 0, length, 1)[:, None],
                       fallback)
    return normals.reshape(-1, 3, 3)


def _fmt(values: np.ndarray, decimals: int) -> list[str]:
    """Rows of numbers as short text: rounded, trailing zeros dropped (Meshcat replays
    carry the .obj text, so its length is the replay's size)."""
    rounded = np.round(values, decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
    out = []
    for row in rounded:
        out.append(" ".join(f"{x:.{decimals}f}".rstrip("0").rstrip(".") or "0" for x in row))
    return out


def _obj_text(parts, mtl_name: str | None) -> str:
    """A Wavefront .obj of the parts, with positions shared (a closed mesh stays closed),
    crease-aware normals, and one material per part when `mtl_name` is given."""
    lines = ["# converted by object-impedance (diagrams/world/model_files.py)"]
    if mtl_name:
        lines.append(f"mtllib {mtl_name}")
    v_base = n_base = 0
    for i, (verts, faces, _rgba) in enumerate(parts):
        normals = _corner_normals(verts, faces).reshape(-1, 3)
        quantized = np.round(normals, 4)
        unique, normal_index = np.unique(quantized, axis=0, return_inverse=True)
        normal_index = normal_index.reshape(-1, 3)
        lines += ["v " + s for s in _fmt(verts, 6)]
        lines += ["vn " + s for s in _fmt(unique, 4)]
        if mtl_name:
            lines.append(f"usemtl m{i}")
        fv = faces + v_base + 1
        fn = normal_index + n_base + 1
        lines += [
            f"f {a}//{x} {b}//{y} {c}//{z}"
            for (a, b, c), (x, y, z) in zip(fv.tolist(), fn.tolist())
        ]
        v_base += len(verts)
        n_base += len(unique)
    return "\n".join(lines) + "\n"


def _mtl_text(parts) -> str:
    lines = ["# converted by object-impedance (diagrams/world/model_files.py)"]
    for i, (_v, _f, (r, g, b, a)) in enumerate(parts):
        lines += [f"newmtl m{i}", f"Ka {r} {g} {b}", f"Kd {r} {g} {b}", "Ks 0.1 0.1 0.1",
                  "Ns 20", f"d {a}", ""]
    return "\n".join(lines)


def digest(*chunks) -> str:
    h = hashlib.sha256()
    for c in chunks:
        h.update(c if isinstance(c, bytes) else repr(c).encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


class MeshJob:
    """One mesh to convert: its source, role ("visual" or "collision"), face budget (None:
    keep every face) and output path in the cache, named by a hash of all of them."""

    def __init__(self, source: pathlib.Path, role: str, face_budget, meshes_dir: pathlib.Path,
                 content_digest: str):
        self.source = source
        self.role = role
        self.face_budget = face_budget
        self.key = digest(CONVERSION_VERSION, role, face_budget, content_digest)
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", source.stem)[:40]
        self.obj = meshes_dir / f"{stem}-{role}-{self.key}.obj"

    def run(self):
        """Converts unless the result is there; writes the .mtl before the .obj, each
        atomically, so an .obj in the cache always has its materials."""
        if self.obj.is_file():
            return
        parts = _load_parts(self.source)
        if self.face_budget is not None:
            parts = _decimate(parts, self.face_budget)
        mtl_name = None
        if self.role == "visual":
            mtl = self.obj.with_suffix(".mtl")
            write_text_atomic(mtl, _mtl_text(parts))
            mtl_name = mtl.name
        write_text_atomic(self.obj, _obj_text(parts, mtl_name))


def mean_color(path: pathlib.Path) -> tuple[float, float, float, float]:
    """The area-weighted mean color of a mesh file: the one color its link shows when the
    collision mesh stands in for it (visual_meshes="collision")."""
    if not needs_conversion(path):
        return (0.8, 0.8, 0.8, 1.0)
    parts = _load_parts(path)
    areas = []
    for verts, faces, _ in parts:
        tri = verts[faces]
        areas.append(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                          axis=1).sum())
    w = np.asarray(areas) + 1e-12
    rgba = (np.asarray([p[2] for p in parts]) * w[:, None]).sum(axis=0) / w.sum()
    return tuple(float(round(c, 3)) for c in rgba)
