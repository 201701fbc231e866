"""diagrams.world.model_files: model specs resolve, unloadable meshes convert into a cache that a
second run reuses, and the registry Panda loads into Drake with its mesh visuals.

The conversion tests need the extra `robots` (trimesh, pycollada, fast-simplification,
example-robot-data); they skip only when it is not installed."""

import importlib.util
import os
import pathlib
import sys
import textwrap

import numpy as np
import pytest
from pydrake.geometry import ReadObjToTriangleSurfaceMesh, Role, SceneGraph
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex

from diagrams.world import model_files
from diagrams.world.model_files import (
    loadable_model_file,
    register_packages,
    registry_packages,
    resolve_model_file,
)
from diagrams.world.plant import MODELS

PANDA = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
PANDA_LINKS_WITH_MESH_VISUALS = [f"panda_link{i}" for i in range(8)] + [
    "panda_hand", "panda_leftfinger", "panda_rightfinger"]
HINT = 'pip install -e ".[robots]"'

_MISSING = [m for m in ("trimesh", "collada", "fast_simplification")
            if importlib.util.find_spec(m) is None]
needs_trimesh = pytest.mark.skipif(
    bool(_MISSING), reason=f"robots extra not installed (no {_MISSING}); {HINT}")
needs_robot_data = pytest.mark.skipif(
    "example-robot-data" not in registry_packages(),
    reason=f"example-robot-data not installed; {HINT}",
)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The conversion cache in this test's tmp folder."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(model_files.CACHE_ENV, str(folder))
    return folder


def write_box_stl(path: pathlib.Path, extents=(0.1, 0.2, 0.3), center=(0.01, 0.02, 0.03)):
    import trimesh

    box = trimesh.creation.box(extents=extents)
    box.apply_translation(center)
    box.export(path)
    return box.bounds


def write_box_dae(path: pathlib.Path, extents=(0.05, 0.05, 0.1), rgba=(255, 0, 0, 255)):
    import trimesh

    box = trimesh.creation.box(extents=extents)
    box.visual.face_colors = rgba
    path.write_bytes(trimesh.exchange.dae.export_collada(box))
    return box.bounds


def write_urdf(folder: pathlib.Path, visual="box.dae", collision="box.stl") -> pathlib.Path:
    """A one-link URDF whose meshes are referenced relative to it, as robot packages do."""
    urdf = folder / "tiny.urdf"
    urdf.write_text(textwrap.dedent(f"""\
        <?xml version="1.0"?>
        <robot name="tiny">
          <link name="base">
            <inertial>
              <mass value="1"/>
              <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
            </inertial>
            <visual><geometry><mesh filename="{visual}"/></geometry></visual>
            <collision><geometry><mesh filename="{collision}"/></geometry></collision>
          </link>
        </robot>
        """))
    return urdf


def geometries(model_file, role, weld=None):
    """(plant, scene graph, [(body name, shape)]) of one model file parsed into a plant,
    with body `weld` (if given) welded to the world."""
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    parser = Parser(plant)
    register_packages(parser.package_map())
    parser.AddModels(str(model_file))
    if weld:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(weld))
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    shapes = []
    for i in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), role):
            shapes.append((body.name(), inspector.GetShape(g)))
    return plant, scene_graph, shapes


def mesh_path(mesh) -> pathlib.Path:
    """The file a Drake Mesh shape was read from."""
    return pathlib.Path(mesh.source().path())


def obj_bounds(path) -> np.ndarray:
    """Vertex bounds of an .obj as Drake reads it."""
    v = np.array([v for v in ReadObjToTriangleSurfaceMesh(str(path)).vertices()])
    return np.array([v.min(axis=0), v.max(axis=0)])


# ----------------------------------------------------------------------------- resolving


def test_relative_spec_is_in_the_shipped_models_folder():
    assert resolve_model_file("humanoid_two_arm.sdf") == MODELS / "humanoid_two_arm.sdf"


def test_absolute_path_and_file_uri(tmp_path):
    f = tmp_path / "m.sdf"
    f.write_text("<sdf version='1.9'/>")
    assert resolve_model_file(str(f)) == f
    assert resolve_model_file(f) == f
    assert resolve_model_file(f"file://{f}") == f


def test_drake_default_package():
    path = resolve_model_file("package://drake/examples/acrobot/Acrobot.urdf")
    assert path.is_file()
    drake = pathlib.Path(PackageMap().GetPath("drake"))
    assert path.samefile(drake / "examples/acrobot/Acrobot.urdf")


@needs_robot_data
def test_registry_package():
    path = resolve_model_file(PANDA)
    assert path.is_file() and path.name == "panda.urdf"
    assert path.parts[-5:] == (
        "example-robot-data", "robots", "panda_description", "urdf", "panda.urdf")
    assert "cmeel.prefix" in path.parts  # found in the wheel's data prefix, not hard-coded


@needs_robot_data
def test_register_packages_adds_registry_packages():
    package_map = PackageMap()
    added = register_packages(package_map)
    assert "example-robot-data" in added
    assert pathlib.Path(package_map.GetPath("example-robot-data")) == added["example-robot-data"]
    assert register_packages(package_map) == {}  # a second call leaves the map alone


def test_missing_file_names_the_path():
    with pytest.raises(FileNotFoundError, match=r"no_such_robot\.urdf.*does not exist"):
        resolve_model_file("no_such_robot.urdf")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve_model_file("package://drake/examples/no_such_robot.urdf")


def test_unknown_package_names_it_and_the_extra():
    with pytest.raises(ValueError) as err:
        resolve_model_file("package://no_such_package/robot.urdf")
    message = str(err.value)
    assert "no_such_package" in message and HINT in message and "\n" not in message


def test_bad_specs():
    with pytest.raises(ValueError, match="unsupported URI scheme"):
        resolve_model_file("http://example.com/robot.urdf")
    with pytest.raises(ValueError, match="package://<package>/<path"):
        resolve_model_file("package://drake")
    with pytest.raises(ValueError, match="expected a path"):
        resolve_model_file("")


def test_missing_registry_package_says_which_extra(monkeypatch):
    monkeypatch.setattr(model_files, "registry_packages", lambda: {})
    with pytest.raises(ValueError, match=r"'example-robot-data' is not installed.*\.\[robots\]"):
        resolve_model_file(PANDA)


# ----------------------------------------------------------------------------- converting


def test_nothing_to_convert_returns_the_file_itself(cache):
    path = MODELS / "humanoid_two_arm.sdf"
    assert loadable_model_file(path) == path
    assert not cache.exists()


def test_visual_meshes_option_is_checked(tmp_path):
    with pytest.raises(ValueError, match=r"visual_meshes='low'.*'full', 'decimated', 'collision'"):
        loadable_model_file(tmp_path / "x.urdf", visual_meshes="low")


def test_missing_model_and_mesh(tmp_path, cache):
    with pytest.raises(FileNotFoundError, match="nope.urdf"):
        loadable_model_file(tmp_path / "nope.urdf")
    urdf = write_urdf(tmp_path, visual="gone.stl", collision="gone.stl")
    with pytest.raises(FileNotFoundError, match=r"mesh 'gone\.stl' resolves to .*gone\.stl"):
        loadable_model_file(urdf)


def test_missing_trimesh_says_which_extra(tmp_path, cache, monkeypatch):
    (tmp_path / "box.stl").write_bytes(b"solid x\nendsolid x\n")
    urdf = write_urdf(tmp_path, visual="box.stl", collision="box.stl")
    monkeypatch.setitem(sys.modules, "trimesh", None)  # makes `import trimesh` fail
    with pytest.raises(ModuleNotFoundError,
                       match=r"trimesh.*install the robots extra: pip install -e \"\.\[robots\]\""):
        loadable_model_file(urdf)


@needs_trimesh
def test_stl_converts_to_a_urdf_drake_parses(tmp_path, cache):
    bounds = write_box_stl(tmp_path / "box.stl")
    urdf = write_urdf(tmp_path, visual="box.stl", collision="box.stl")
    with pytest.raises(RuntimeError, match=r"\.stl"):
        geometries(urdf, Role.kProximity)  # what this module is for
    out = loadable_model_file(urdf, visual_meshes="full")
    assert out != urdf and cache in out.parents
    for role in (Role.kProximity, Role.kIllustration):
        _, _, shapes = geometries(out, role)
        assert len(shapes) == 1
        body, mesh = shapes[0]
        assert body == "base" and mesh.extension() == ".obj"
        assert mesh_path(mesh).is_file()
        np.testing.assert_allclose(obj_bounds(mesh_path(mesh)), bounds, atol=1e-6)
    leftovers = [p for p in cache.rglob("*") if p.name.startswith(".")]
    assert leftovers == []  # atomic writes leave no temporary files


@needs_trimesh
def test_dae_visual_keeps_its_color_and_is_decimated_to_the_budget(tmp_path, cache):
    import trimesh

    bounds = write_box_dae(tmp_path / "box.dae", rgba=(255, 0, 0, 255))
    write_box_stl(tmp_path / "box.stl")
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)  # 5120 faces
    sphere.visual.face_colors = (0, 0, 255, 255)
    (tmp_path / "ball.dae").write_bytes(trimesh.exchange.dae.export_collada(sphere))

    out = loadable_model_file(write_urdf(tmp_path, visual="box.dae"))
    _, _, shapes = geometries(out, Role.kIllustration)
    (_, mesh), = shapes
    np.testing.assert_allclose(obj_bounds(mesh_path(mesh)), bounds, atol=1e-6)
    mtl = mesh_path(mesh).with_suffix(".mtl").read_text()
    assert "Kd 1.0 0.0 0.0" in mtl

    ball = loadable_model_file(write_urdf(tmp_path, visual="ball.dae"), face_budget=500)
    (_, mesh), = geometries(ball, Role.kIllustration)[2]
    faces = ReadObjToTriangleSurfaceMesh(mesh_path(mesh)).num_triangles()
    assert 250 <= faces <= 600, faces
    assert "Kd 0.0 0.0 1.0" in mesh_path(mesh).with_suffix(".mtl").read_text()


@needs_trimesh
def test_collision_option_shows_the_collision_mesh(tmp_path, cache):
    write_box_dae(tmp_path / "box.dae", extents=(0.05, 0.05, 0.1))
    bounds = write_box_stl(tmp_path / "box.stl", extents=(0.3, 0.3, 0.3))
    out = loadable_model_file(write_urdf(tmp_path), visual_meshes="collision")
    (_, visual), = geometries(out, Role.kIllustration)[2]
    (_, collision), = geometries(out, Role.kProximity)[2]
    assert mesh_path(visual) == mesh_path(collision)
    np.testing.assert_allclose(obj_bounds(mesh_path(visual)), bounds, atol=1e-6)
    assert 'rgba="1.0 0.0 0.0 1.0"' in out.read_text()  # the visual mesh's color


@needs_trimesh
def test_second_run_hits_the_cache_and_a_changed_source_converts_again(tmp_path, cache):
    write_box_stl(tmp_path / "box.stl")
    urdf = write_urdf(tmp_path, visual="box.stl", collision="box.stl")
    out = loadable_model_file(urdf)
    files = sorted(p for p in cache.rglob("*") if p.is_file())
    mtimes = {p: p.stat().st_mtime_ns for p in files}

    assert loadable_model_file(urdf) == out
    assert sorted(p for p in cache.rglob("*") if p.is_file()) == files
    assert {p: p.stat().st_mtime_ns for p in files} == mtimes  # nothing rewritten

    new_bounds = write_box_stl(tmp_path / "box.stl", extents=(0.4, 0.4, 0.4), center=(0, 0, 0))
    changed = loadable_model_file(urdf)
    assert changed != out
    (_, mesh), = geometries(changed, Role.kProximity)[2]
    np.testing.assert_allclose(obj_bounds(mesh_path(mesh)), new_bounds, atol=1e-6)

    urdf.write_text(urdf.read_text().replace('name="tiny"', 'name="tiny2"'))
    assert loadable_model_file(urdf) not in (out, changed)
    assert {p: p.stat().st_mtime_ns for p in files} == mtimes  # old results left alone


# ----------------------------------------------------------------------------- the Panda


@pytest.fixture(scope="module")
def panda_cache(tmp_path_factory):
    folder = tmp_path_factory.mktemp("panda_cache")
    old = os.environ.get(model_files.CACHE_ENV)
    os.environ[model_files.CACHE_ENV] = str(folder)
    yield folder
    if old is None:
        os.environ.pop(model_files.CACHE_ENV, None)
    else:
        os.environ[model_files.CACHE_ENV] = old


@needs_trimesh
@needs_robot_data
def test_panda_loads_with_mesh_visuals(panda_cache):
    out = loadable_model_file(resolve_model_file(PANDA))
    assert panda_cache in out.parents
    plant, _, visuals = geometries(out, Role.kIllustration, weld="panda_link0")
    assert plant.num_positions() == 9  # 7 arm joints + 2 fingers
    assert sorted({body for body, _ in visuals}) == sorted(PANDA_LINKS_WITH_MESH_VISUALS)
    assert all(shape.extension() == ".obj" for _, shape in visuals)
    _, _, collisions = geometries(out, Role.kProximity, weld="panda_link0")
    assert {type(s).__name__ for _, s in collisions} == {"Mesh", "Box"}


@needs_trimesh
@needs_robot_data
def test_two_pandas_welded_apart(panda_cache):
    from pydrake.math import RigidTransform

    out = loadable_model_file(resolve_model_file(PANDA))
    plant = MultibodyPlant(5e-4)
    for prefix, y in (("left", 0.35), ("right", -0.35)):
        parser = Parser(plant, model_name_prefix=prefix)
        register_packages(parser.package_map())
        (instance,) = parser.AddModels(str(out))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", instance),
                         RigidTransform([0, y, 0]))
    plant.Finalize()
    assert plant.num_positions() == 18
    left = plant.GetModelInstanceByName("left::panda")
    joint = plant.GetJointByName("panda_joint1", left)
    assert joint.type_name() == "revolute"
    assert joint.default_damping() == pytest.approx(0.003)
    assert plant.num_actuators() == 0  # the URDF has no <transmission>: no JointActuators


@needs_trimesh
def test_sdformat_with_drake_elements_converts(tmp_path, cache):
    bounds = write_box_stl(tmp_path / "box.stl")
    sdf = tmp_path / "tiny.sdf"
    sdf.write_text(textwrap.dedent("""\
        <?xml version="1.0"?>
        <sdf version="1.9" xmlns:drake="http://drake.mit.edu">
          <model name="tiny">
            <link name="base">
              <visual name="v"><geometry><mesh><uri>box.stl</uri></mesh></geometry></visual>
              <collision name="c">
                <geometry><mesh><uri>box.stl</uri><scale>2 2 2</scale></mesh></geometry>
                <drake:proximity_properties>
                  <drake:mu_static>0.7</drake:mu_static>
                </drake:proximity_properties>
              </collision>
            </link>
          </model>
        </sdf>
        """))
    out = loadable_model_file(sdf, visual_meshes="full")
    text = out.read_text()
    assert "<drake:mu_static>0.7</drake:mu_static>" in text and "box.stl" not in text
    _, _, ((_, visual),) = geometries(out, Role.kIllustration)
    _, _, ((_, collision),) = geometries(out, Role.kProximity)
    np.testing.assert_allclose(obj_bounds(mesh_path(visual)), bounds, atol=1e-6)
    np.testing.assert_allclose(collision.scale3(), [2, 2, 2])


@needs_trimesh
def test_interrupted_conversion_leaves_no_model_file(tmp_path, cache, monkeypatch):
    write_box_dae(tmp_path / "box.dae")
    write_box_stl(tmp_path / "box.stl")
    urdf = write_urdf(tmp_path)
    from diagrams.world import mesh_conversion

    real = mesh_conversion._load_parts
    calls = []

    def fail_second(path):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt  # as if the run were stopped mid-way
        return real(path)

    monkeypatch.setattr(mesh_conversion, "_load_parts", fail_second)
    with pytest.raises(KeyboardInterrupt):
        loadable_model_file(urdf)
    assert not (cache / "models").exists() or not any((cache / "models").rglob("*.urdf"))
    assert [p for p in cache.rglob("*") if p.name.startswith(".")] == []
    monkeypatch.setattr(mesh_conversion, "_load_parts", real)
    out = loadable_model_file(urdf)
    assert len(geometries(out, Role.kIllustration)[2]) == 1


@needs_trimesh
def test_concurrent_conversions_agree(tmp_path, cache):
    from concurrent.futures import ThreadPoolExecutor

    write_box_dae(tmp_path / "box.dae")
    bounds = write_box_stl(tmp_path / "box.stl")
    urdf = write_urdf(tmp_path)
    with ThreadPoolExecutor(4) as pool:
        outs = set(pool.map(lambda _: loadable_model_file(urdf), range(4)))
    (out,) = outs
    (_, collision), = geometries(out, Role.kProximity)[2]
    np.testing.assert_allclose(obj_bounds(mesh_path(collision)), bounds, atol=1e-6)
    assert [p for p in cache.rglob("*") if p.name.startswith(".")] == []
