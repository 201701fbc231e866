"""How Meshcat shows an experiment: the camera framed on the robot and the object, the
floor grid under them.

Meshcat's default camera looks at the world origin from a few metres away, and its ground
grid lies in the plane z = 0. Our robot's torso is welded at the origin and its arms hang
below it (the object is at z = -0.4 m), so by default the robot is small and the grid cuts
through the arms. `frame_camera` puts the camera on a three-quarter view of the bounding
box of the robot's bodies and the object at the current state, and draws a floor (a
plate with grid lines) just below the lowest of them. Both are scene properties, so they
are also in the `Meshcat.StaticHtml()` of a recording (replay.html). (Meshcat's own grid
is hidden rather than moved: moved to the robot's feet, headless Chromium drew only its
far half.)
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform

# The three-quarter view: from the front-right (the arms reach along +y) and above.
AZIMUTH_DEG = 40.0  # from +y towards +x
ELEVATION_DEG = 25.0
FOV_DEG = 75.0  # Meshcat's default perspective camera (vertical field of view)


def scene_bounds(exp, root_context) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners (m, world frame) of the box around every body origin and
    every frame of the robot and the object in `root_context` (the root diagram's)."""
    plant = exp.world.plant
    context = plant.GetMyContextFromRoot(root_context)
    points = []
    for instance in [*exp.world.robot_instances, exp.world.object_instance]:
        for index in plant.GetBodyIndices(instance):
            points.append(plant.EvalBodyPoseInWorld(context, plant.get_body(index))
                          .translation())
        for index in plant.GetFrameIndices(instance):
            points.append(plant.get_frame(index).CalcPoseInWorld(context).translation())
    points = np.array(points)
    return points.min(axis=0), points.max(axis=0)


def camera_pose(lower, upper, azimuth_deg=AZIMUTH_DEG, elevation_deg=ELEVATION_DEG,
                fill=0.6) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target) that shows the box [lower, upper] from the given view:
    its bounding sphere subtends `fill` of the camera's vertical field of view."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    target = 0.5 * (lower + upper)
    radius = max(0.5 * np.linalg.norm(upper - lower), 0.05)
    distance = radius / np.sin(fill * np.deg2rad(FOV_DEG) / 2)
    az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    direction = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
    return target + distance * direction, target


def _grid_step(size):
    """A round grid spacing (m) giving about ten lines over `size`."""
    step = 10 ** np.floor(np.log10(size / 10))
    for factor in (1, 2, 5, 10):
        if size / (factor * step) <= 12:
            return factor * step
    return 10 * step


def draw_floor(meshcat, lower, upper, floor_z, path="/floor"):
    """A light plate with grid lines at height floor_z under the box [lower, upper] (three
    times its footprint), in place of Meshcat's own ground grid."""
    centre = 0.5 * (np.asarray(lower, float) + np.asarray(upper, float))
    size = 3 * max(float(np.max((np.asarray(upper) - np.asarray(lower))[:2])), 0.1)
    meshcat.SetObject(f"{path}/plate", Box(size, size, 0.002 * size),
                      Rgba(0.86, 0.86, 0.84, 1.0))
    meshcat.SetTransform(f"{path}/plate", RigidTransform(
        [centre[0], centre[1], floor_z - 0.001 * size]))
    step = _grid_step(size)
    ticks = np.arange(-np.floor(size / 2 / step), np.floor(size / 2 / step) + 1) * step
    half = size / 2
    starts, ends = [], []
    cx, cy = centre[0], centre[1]
    for t in ticks:  # one line along y and one along x per tick
        starts += [[cx + t, cy - half, floor_z], [cx - half, cy + t, floor_z]]
        ends += [[cx + t, cy + half, floor_z], [cx + half, cy + t, floor_z]]
    meshcat.SetLineSegments(f"{path}/grid", np.array(starts).T, np.array(ends).T, 1.0,
                            Rgba(0.55, 0.55, 0.55, 1.0))
    return step


def frame_camera(meshcat, exp, root_context, floor_margin_m=None) -> dict:
    """Frames Meshcat's camera on the robot and the object of `exp` at the state in
    `root_context` (three-quarter view), hides Meshcat's ground grid (the plane z = 0,
    which cuts through the arms) and world axes, and draws a floor just below the robot
    and the object. Returns what it set (camera, target, floor_z), for the console or a test."""
    lower, upper = scene_bounds(exp, root_context)
    camera, target = camera_pose(lower, upper)
    if floor_margin_m is None:
        floor_margin_m = 0.15 * float(np.max(upper - lower))
    floor_z = float(lower[2] - floor_margin_m)
    meshcat.SetCameraPose(camera, target)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)  # the world triad sticks out of the torso
    draw_floor(meshcat, lower, upper, floor_z)
    return {"camera": camera, "target": target, "floor_z": floor_z}
