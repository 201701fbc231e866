"""Robot model files: where a model spec points, and a copy of it that Drake 1.51 can load.

Real robot descriptions (e.g. the Panda of the registry package `example-robot-data`) refer
to meshes in formats Drake 1.51 does not read (.dae visuals, .stl collisions): its parser
throws on them. Rather than shipping converted copies, `loadable_model_file` converts the
meshes with trimesh on first use into a cache and writes a rewritten copy of the model
file that points at the converted .obj files; later runs find it there.

    parser = Parser(plant)
    register_packages(parser.package_map())
    spec = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
    parser.AddModels(str(loadable_model_file(resolve_model_file(spec))))

trimesh, pycollada and fast-simplification come with the optional extra `robots`
(pip install -e ".[robots]"); this module imports them only when a mesh needs converting.
"""

import importlib.resources
import os
import pathlib
import re
import site
import sys
import sysconfig
import xml.etree.ElementTree as ET

import numpy as np

from diagrams.files import write_text_atomic
from diagrams.scenario.robot_description import VISUAL_MESH_OPTIONS
from diagrams.world.mesh_conversion import (  # noqa: F401 (DRAKE_MESH_SUFFIXES re-exported)
    CONVERSION_VERSION,
    DRAKE_MESH_SUFFIXES,
    ROBOTS_EXTRA_HINT,
    MeshJob,
    digest,
    mean_color,
    needs_conversion,
)

# Faces per visual mesh file after decimation. For two Pandas, one published Meshcat frame
# (meshcat.StaticHtml()) is 7.6 MB with it against 26 MB with the full meshes (a recorded
# replay must stay under ~20 MB), and the links keep their shapes and colors.
DECIMATED_FACES = 3000
CACHE_ENV = "OBJECT_IMPEDANCE_CACHE"
# The shipped models (package data of an installed copy, the folder models/ of a checkout),
# found through the import system, not relative to this file.
MODELS = pathlib.Path(str(importlib.resources.files("models")))
# Registry packages this project knows robot models from, and the extra that installs them.
REGISTRY_PACKAGES = {"example-robot-data": "robots"}


# ----------------------------------------------------------------------------------------
# Packages and model specs


def _site_dirs() -> list[pathlib.Path]:
    """The folders pip installs into for this interpreter (venv, user site, sys.path), in
    order, without repeats: where registry packages put their data prefixes."""
    candidates = [sysconfig.get_paths().get(k) for k in ("purelib", "platlib")]
    try:
        candidates += site.getsitepackages()
    except AttributeError:  # some embedded interpreters lack it
        pass
    candidates.append(site.getusersitepackages())
    candidates += sys.path
    dirs, seen = [], set()
    for c in candidates:
        if not c:
            continue
        p = pathlib.Path(c)
        key = str(p.resolve()) if p.exists() else None
        if key and key not in seen:
            seen.add(key)
            dirs.append(p)
    return dirs


def registry_packages() -> dict[str, pathlib.Path]:
    """ROS-style packages that registry (pip) packages installed: each cmeel prefix
    (`<site-packages>/cmeel.prefix`, used by example-robot-data and other robotics wheels)
    lists its packages in an ament index, and package `name` lives in `share/name`, which is
    what `package://name/...` means to ROS. Maps package name to its folder."""
    found: dict[str, pathlib.Path] = {}
    for d in _site_dirs():
        share = d / "cmeel.prefix" / "share"
        index = share / "ament_index" / "resource_index" / "packages"
        if not index.is_dir():
            continue
        for entry in sorted(index.iterdir()):
            folder = share / entry.name
            if folder.is_dir() and entry.name not in found:
                found[entry.name] = folder
    return found


def register_packages(package_map) -> dict[str, pathlib.Path]:
    """Adds the registry packages (see `registry_packages`) to a Drake PackageMap, e.g.
    `parser.package_map()`, so that the package:// URIs inside their model files resolve.
    A package the map already has is left as it is. Returns the packages it added."""
    added = {}
    for name, folder in registry_packages().items():
        if not package_map.Contains(name):
            package_map.Add(name, str(folder))
            added[name] = folder
    return added


def _drake_package_map():
    """Drake's default PackageMap (the packages `drake` and `drake_models`), as a fresh
    Parser has it."""
    from pydrake.multibody.parsing import PackageMap

    return PackageMap()


def _package_folder(package: str, context: str, package_map=None) -> pathlib.Path:
    """The folder of `package`: a registry package, else one `package_map` (Drake's default
    map when None) knows. One-line errors start with `context` (what named the package)
    and say what would provide it."""
    registry = registry_packages()
    if package in registry and (package_map is None or not package_map.Contains(package)):
        return registry[package]
    pm = package_map if package_map is not None else _drake_package_map()
    if pm.Contains(package):
        try:
            return pathlib.Path(pm.GetPath(package))
        except RuntimeError as e:  # a remote package (drake_models) that cannot be fetched
            first = next((ln for ln in str(e).splitlines() if ln.strip()), "")
            raise FileNotFoundError(
                f"{context}: Drake package {package!r} could not be fetched ({first.strip()})"
            ) from None
    if package in REGISTRY_PACKAGES:
        extra = REGISTRY_PACKAGES[package]
        raise ValueError(f"{context}: package {package!r} is not installed; "
                         f'install the {extra} extra: pip install -e ".[{extra}]"')
    known = sorted(set(pm.GetPackageNames()) | set(registry))
    raise ValueError(
        f"{context}: unknown package {package!r}; expected one of {known} "
        f"(registry robot packages such as {sorted(REGISTRY_PACKAGES)}: {ROBOTS_EXTRA_HINT})"
    )


def _split_uri(uri: str, context: str) -> tuple[str, str]:
    """(package, path inside it) of `package://<package>/<path>` (or model://)."""
    rest = uri.split("://", 1)[1]
    package, _, inner = rest.partition("/")
    if not package or not inner:
        raise ValueError(f"{context}: expected package://<package>/<path to a file>")
    return package, inner


def resolve_model_file(spec) -> pathlib.Path:
    """The model file a scenario names. `spec` is one of
      - a path relative to the shipped models folder (MODELS), e.g.
        "humanoid_two_arm.sdf";
      - an absolute path (or file:// URI);
      - `package://<package>/<path>`: a package Drake's PackageMap knows by default, or a
        ROS-style package installed from the registry (example-robot-data, from the extra
        `robots`).
    Raises ValueError for a malformed spec or an unknown package, FileNotFoundError for a
    file that is not there; each names the bad value."""
    if not isinstance(spec, (str, os.PathLike)) or not str(spec).strip():
        raise ValueError(
            f"model file {spec!r}: expected a path relative to models/, an absolute path "
            "or package://<package>/<path>"
        )
    text = str(spec).strip()
    if "://" in text:
        if text.startswith("file://"):
            path = pathlib.Path(text[len("file://"):])
        elif text.startswith(("package://", "model://")):
            package, inner = _split_uri(text, f"model file {text!r}")
            path = _package_folder(package, f"model file {text!r}") / inner
        else:
            raise ValueError(
                f"model file {text!r}: unsupported URI scheme; expected package://, "
                "file://, an absolute path or a path relative to models/"
            )
    else:
        path = pathlib.Path(text).expanduser()
        if not path.is_absolute():
            path = MODELS / path
    if not path.is_file():
        what = "is a folder, not a model file" if path.is_dir() else "does not exist"
        raise FileNotFoundError(f"model file {text!r}: {path} {what}")
    return path


# ----------------------------------------------------------------------------------------
# The cache, and the model files that point at converted meshes


def cache_dir() -> pathlib.Path:
    """Where converted meshes and rewritten model files go: $OBJECT_IMPEDANCE_CACHE, else
    object-impedance in the user's cache folder ($XDG_CACHE_HOME, default ~/.cache)."""
    if os.environ.get(CACHE_ENV):
        return pathlib.Path(os.environ[CACHE_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache"
    return pathlib.Path(base).expanduser() / "object-impedance"


class _ModelFile:
    """A URDF or SDFormat file parsed for its mesh references."""

    def __init__(self, path: pathlib.Path, package_map):
        self.path = path
        self.kind = {".urdf": "urdf", ".sdf": "sdf"}.get(path.suffix.lower())
        if self.kind is None:
            raise ValueError(f"model file {path}: expected a .urdf or .sdf file")
        self.text = path.read_bytes()
        try:
            self.root = ET.fromstring(self.text)
        except ET.ParseError as e:
            raise ValueError(f"model file {path}: not well-formed XML ({e})") from None
        self.package_map = package_map
        # Keep the source's namespace prefixes (drake:, xacro:) when writing it back.
        for prefix, uri in re.findall(rb'xmlns:([A-Za-z_][\w.-]*)\s*=\s*"([^"]*)"', self.text):
            try:
                ET.register_namespace(prefix.decode(), uri.decode())
            except ValueError:  # a reserved prefix (ns0, ...): ElementTree names it itself
                pass

    def mesh_uri_element(self, mesh):
        """(element, attribute name or None for text) holding a <mesh>'s file reference."""
        if self.kind == "urdf":
            return (mesh, "filename") if mesh.get("filename") else (None, None)
        uri = mesh.find("uri")
        return (uri, None) if uri is not None and (uri.text or "").strip() else (None, None)

    @staticmethod
    def get_ref(element, attr) -> str:
        return (element.get(attr) if attr else element.text or "").strip()

    @staticmethod
    def set_ref(element, attr, value: str):
        if attr:
            element.set(attr, value)
        else:
            element.text = value

    def resolve(self, ref: str) -> pathlib.Path:
        """The file a reference in the model points at (package://, model://, file://,
        absolute or relative to the model file)."""
        if ref.startswith(("package://", "model://")):
            context = f"model file {self.path}: mesh {ref!r}"
            package, inner = _split_uri(ref, context)
            path = _package_folder(package, context, self.package_map) / inner
        elif ref.startswith("file://"):
            path = pathlib.Path(ref[len("file://"):])
        elif "://" in ref:
            raise ValueError(f"model file {self.path}: unsupported URI {ref!r}")
        else:
            path = pathlib.Path(ref)
            if not path.is_absolute():
                path = self.path.parent / path
        if not path.is_file():
            raise FileNotFoundError(
                f"model file {self.path}: mesh {ref!r} resolves to {path}, which does not exist"
            )
        return path

    def links(self):
        return list(self.root.iter("link"))

    def meshes(self, element):
        """(mesh element, file element, attribute) under a visual or collision element."""
        for mesh in element.iter("mesh"):
            el, attr = self.mesh_uri_element(mesh)
            if el is not None:
                yield mesh, el, attr

    def other_relative_refs(self):
        """References besides meshes that a copy elsewhere would break: relative SDFormat
        <uri>s (includes, textures) and URDF texture filenames."""
        if self.kind == "sdf":
            return [(u, None) for u in self.root.iter("uri")]
        return [(t, "filename") for t in self.root.iter("texture") if t.get("filename")]

    def serialize(self) -> str:
        return '<?xml version="1.0"?>\n' + ET.tostring(self.root, encoding="unicode") + "\n"


def _collision_as_visual(model: _ModelFile, link, color, index: int):
    """Replaces a link's visuals with copies of its collision geometry in one color."""
    collisions = link.findall("collision")
    for v in link.findall("visual"):
        link.remove(v)
    r, g, b, a = color
    for i, c in enumerate(collisions):
        visual = ET.Element("visual")
        name = c.get("name") or f"collision_{i}"
        if model.kind == "sdf":
            visual.set("name", f"{name}_as_visual")
            for child in c:
                if child.tag in ("pose", "geometry"):
                    visual.append(_copy(child))
            material = ET.SubElement(visual, "material")
            ET.SubElement(material, "diffuse").text = f"{r} {g} {b} {a}"
        else:
            visual.set("name", f"{name}_as_visual")
            for child in c:
                if child.tag in ("origin", "geometry"):
                    visual.append(_copy(child))
            material = ET.SubElement(visual, "material",
                                     name=f"object_impedance_{link.get('name')}_{index}_{i}")
            ET.SubElement(material, "color", rgba=f"{r} {g} {b} {a}")
        link.append(visual)


def _copy(element):
    return ET.fromstring(ET.tostring(element))


def loadable_model_file(path, visual_meshes: str = "decimated", *,
                        face_budget: int = DECIMATED_FACES,
                        package_map=None) -> pathlib.Path:
    """A model file Drake 1.51 can load, with the same robot as `path` (a URDF or SDFormat
    file). If it refers to meshes Drake cannot read (anything but .obj, .gltf, .glb, .vtk;
    e.g. .dae, .stl), each is converted to .obj with trimesh into the cache (`cache_dir()`)
    and a rewritten copy of the model file, pointing at them by absolute path, is written
    there too; that copy is returned. If nothing needs converting, `path` itself is returned.

    visual_meshes: "full" converts visual meshes as they are; "decimated" reduces each
    visual mesh file to about `face_budget` faces (Meshcat replays of the full meshes are
    large); "collision" shows each link's collision geometry as its visual, in the mean
    color of its visual mesh. Colors come as one diffuse color per material, in a .mtl next
    to the .obj. Collision meshes are converted as they are.

    `package_map` resolves package:// URIs in the file (default: Drake's default packages
    plus the registry packages). Results are keyed by a hash of the model file, the meshes
    and these options, so a changed source is converted again; every file is written to a
    temporary name beside its place and then renamed, so an interrupted or concurrent run
    never leaves a partial file. Meshes inside <include>d models are not converted."""
    source = _checked_source(path, visual_meshes, face_budget)
    if package_map is None:
        package_map = _drake_package_map()
        register_packages(package_map)
    model = _ModelFile(source, package_map)
    refs = _mesh_refs(model)
    if not any(needs_conversion(p) for *_, p in refs):
        return pathlib.Path(path)
    # The cache key: this file, the meshes it names (content and place) and the options.
    contents = {p: digest(p.read_bytes()) for p in sorted({p for *_, p in refs})}
    relevant_budget = face_budget if visual_meshes in ("decimated", "collision") else None
    key = digest(CONVERSION_VERSION, model.text, visual_meshes, relevant_budget,
                 sorted((str(p), d) for p, d in contents.items()))
    out = cache_dir() / "models" / key / source.name
    jobs = _point_at_converted(model, source, refs, visual_meshes, face_budget, contents)
    if out.is_file() and all(j.obj.is_file() for j in jobs):
        return out  # converted before: nothing is read or written again
    for j in jobs:
        j.obj.parent.mkdir(parents=True, exist_ok=True)
        j.run()  # meshes first: a model file in the cache always has its meshes
    if visual_meshes == "collision":
        _collisions_as_visuals(model, refs)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, model.serialize())
    return out


def _checked_source(path, visual_meshes: str, face_budget) -> pathlib.Path:
    """The model file `path` resolved, after checking the options (ValueError naming the
    bad one, FileNotFoundError for a missing file)."""
    if visual_meshes not in VISUAL_MESH_OPTIONS:
        raise ValueError(
            f"visual_meshes={visual_meshes!r}: expected one of {list(VISUAL_MESH_OPTIONS)}"
        )
    if isinstance(face_budget, bool) or not isinstance(face_budget, (int, np.integer)) \
            or face_budget < 12:
        raise ValueError(f"face_budget={face_budget!r}: expected an integer >= 12")
    source = pathlib.Path(path).expanduser()
    if not source.is_file():
        raise FileNotFoundError(f"model file {str(path)!r} does not exist")
    return source.resolve()


def _mesh_refs(model: _ModelFile) -> list:
    """Every mesh reference of the model: (link, role, file element, attribute, the
    resolved path). All are read before anything is converted."""
    refs = []
    for link in model.links():
        for role in ("visual", "collision"):
            for element in link.findall(role):
                for _mesh, el, attr in model.meshes(element):
                    refs.append((link, role, el, attr, model.resolve(model.get_ref(el, attr))))
    return refs


def _point_at_converted(model: _ModelFile, source: pathlib.Path, refs, visual_meshes: str,
                        face_budget: int, contents: dict) -> list:
    """Rewrites the model's references to the converted meshes in the cache (and its
    other relative references to absolute ones, so that they work from the cache folder);
    returns the conversions that needs, one MeshJob per mesh, role and face budget."""
    meshes_dir = cache_dir() / "meshes"
    jobs: dict[tuple, MeshJob] = {}

    def converted(p: pathlib.Path, role: str, decimate: bool) -> str:
        """The reference the rewritten file uses for mesh `p`: its .obj in the cache, or
        `p` itself (absolute) when Drake reads it as it is."""
        if not needs_conversion(p):
            return str(p)
        budget = face_budget if role == "visual" and decimate else None
        if (p, role, budget) not in jobs:
            jobs[(p, role, budget)] = MeshJob(p, role, budget, meshes_dir, contents[p])
        return str(jobs[(p, role, budget)].obj)

    for el, attr in model.other_relative_refs():
        ref = model.get_ref(el, attr)
        if ref and "://" not in ref and not pathlib.Path(ref).is_absolute():
            model.set_ref(el, attr, str(source.parent / ref))
    for link, role, el, attr, p in refs:
        if role == "collision":
            model.set_ref(el, attr, converted(p, "collision", decimate=False))
        elif visual_meshes != "collision" or not link.findall("collision"):
            # (a link without collision geometry keeps its visual, decimated)
            model.set_ref(el, attr, converted(p, "visual", decimate=visual_meshes != "full"))
    return list(jobs.values())


def _collisions_as_visuals(model: _ModelFile, refs):
    """visual_meshes="collision": each link with collision geometry shows it, in the mean
    color of its visual mesh."""
    for index, link in enumerate(model.links()):
        if link.findall("collision"):
            visual = [p for lk, role, *_rest, p in refs if lk is link and role == "visual"]
            color = mean_color(visual[0]) if visual else (0.8, 0.8, 0.8, 1.0)
            _collision_as_visual(model, link, color, index)


__all__ = [
    "CACHE_ENV",
    "DECIMATED_FACES",
    "DRAKE_MESH_SUFFIXES",
    "VISUAL_MESH_OPTIONS",
    "cache_dir",
    "loadable_model_file",
    "register_packages",
    "registry_packages",
    "resolve_model_file",
]