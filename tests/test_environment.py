"""Contact with the environment (docs/contact.md "Contact with the environment";
diagrams/world/environment.py, systems/object_contact_wrench.py, diagrams/results/contact_metrics.py):
the object impedance of eq. (1) / (22a) against its closed forms when the held bar meets a
table, the robot-object collision filter, the refusal of bad `environment:` entries, and
the reference ramp.

Closed forms used (eq. 22a: ydd* = M_o^-1 (F - F* - B_o ydot - K_o dy), dy = y - y*,
F the external wrench estimate of eq. 18):
- at rest (ydd = ydot = 0): F = F* + K_o dy, so F_z = F*_z with K_o,z = 0 (force control)
  and F_z = K_o,z e_z with F* = 0 (stiffness);
- sliding at the reference's constant speed v (ydd = 0, ydot = v u): K (p* - p) = friction
  + B v along the motion u (eq. 22a's damping acts on ydot, not on ydot - ydot*), with the
  Coulomb friction mu N, mu Drake's combination 2 mu1 mu2 / (mu1 + mu2).

The simulations are short (1 s at rest, 2 s for a shortened slide) and shared between the
tests through a module cache.
"""

from __future__ import annotations

import importlib.util
import pathlib

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from diagrams.apps.run import simulate
from diagrams.world.validation import load_runs

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONTACT_YAML = ROOT / "scenarios" / "contact.yaml"
PANDA_YAML = ROOT / "scenarios" / "panda.yaml"

# Seconds simulated at rest: the press settles in about 0.12 s (contact at 0.085 s).
REST_S = 1.0


def _scenario(name: str, path: pathlib.Path = CONTACT_YAML):
    [(_, sc)] = load_runs(path, [name])
    sc.output.replay = False
    sc.output.figures = False
    return sc


_RUNS: dict = {}


def _cached(key, make):
    """(scenario, RunResult) of a run, simulated once per module."""
    if key not in _RUNS:
        sc, duration = make()
        result = simulate(sc, name=key[0], duration_s=duration, progress=False)
        assert not result.summary["diverged"], result.summary.get("diverged_reason")
        _RUNS[key] = (sc, result)
    return _RUNS[key]


def _press_force(F_z: float | None = None, contact_model: str | None = None,
                 duration: float = REST_S):
    def make():
        sc = _scenario("press_force")
        if F_z is not None:
            F_star = list(sc.gains.F_star)
            F_star[2] = float(F_z)
            sc.gains.F_star = F_star
        if contact_model is not None:
            sc.environment.contact_model = contact_model
        return sc, duration
    return _cached(("press_force", F_z, contact_model, duration), make)


def _final_normal(log, sc):
    n = np.asarray(sc.environment.normal, float)
    n = n / np.linalg.norm(n)
    return (log["object_contact_wrench_true"][:, :3] @ n,
            log["object_external_wrench_estimated"][:, :3] @ n)


# 1. Force control at rest: F_z = F*_z (eq. 1 with K_o,z = 0).

@pytest.mark.parametrize("F_z", [None, 6.0], ids=["shipped_F_star", "F_star_z_6N"])
def test_force_control_at_rest_matches_F_star(F_z):
    sc, result = _press_force(F_z)
    log, summary = result.log, result.summary
    F_target = float(sc.gains.F_star[2])
    assert F_target == (10.0 if F_z is None else F_z)  # the scenario's, or the changed one
    assert np.asarray(sc.gains.K_o, float)[2, 2] == 0.0, "press_force is force control on z"
    assert np.allclose(np.asarray(sc.gains.F_star, float)[[0, 1, 3, 4, 5]], 0.0)

    true_n, est_n = _final_normal(log, sc)
    assert true_n[-1] == pytest.approx(F_target, rel=0.02)
    # Eq. (18)'s estimate, from the hand sensors only, against Drake's contact results.
    assert est_n[-1] == pytest.approx(true_n[-1], rel=0.02)
    # The object is at rest at the end (the closed form's premise).
    v_obj = log["object_state_true"][-1, 7:13]
    assert np.linalg.norm(v_obj) < 1e-3, v_obj
    # The squeeze is regulated meanwhile.
    target = float(sc.interaction_force_target_N[0])
    assert target == 20.0
    assert abs(float(log["interaction_force_measured"][-1, 0]) - target) < 0.5
    # The bar came straight down: no lateral drift (normal = z).
    p = log["object_state_true"][:, 4:7]
    n = np.asarray(sc.environment.normal, float) / np.linalg.norm(sc.environment.normal)
    d = p - p[0]
    lateral = d - np.outer(d @ n, n)
    assert np.max(np.linalg.norm(lateral, axis=1)) < 2e-3
    # summary.json says the same (diagrams/results/contact_metrics.py).
    assert summary["contact_normal_force_final_N"] == pytest.approx(true_n[-1], abs=1e-9)
    assert summary["contact_normal_force_estimated_final_N"] == pytest.approx(est_n[-1],
                                                                              abs=1e-9)
    assert summary["contact_normal_force_target_N"] == pytest.approx(F_target, rel=1e-6)
    assert summary["contact_force_final_N"] == pytest.approx(
        list(log["object_contact_wrench_true"][-1, :3]), abs=1e-9)


# 2. Stiffness at rest: F_z = K_o,z e_z (eq. 1 with F* = 0).

def test_stiffness_at_rest_matches_K_times_error():
    def make():
        return _scenario("press_stiffness"), REST_S
    sc, result = _cached(("press_stiffness",), make)
    log = result.log
    K_z = float(np.asarray(sc.gains.K_o, float)[2, 2])
    assert K_z > 0 and np.allclose(sc.gains.F_star, 0.0)
    # e_z = estimated z - desired z, from the logs (not from contact_metrics).
    e_z = float(log["object_pose_estimated"][-1, 2] - log["object_pose_desired"][-1, 2])
    assert e_z > 0, "the table holds the bar above its reference"
    true_n, est_n = _final_normal(log, sc)
    assert np.linalg.norm(log["object_state_true"][-1, 7:13]) < 1e-3
    assert true_n[-1] == pytest.approx(K_z * e_z, rel=0.02)
    assert est_n[-1] == pytest.approx(true_n[-1], rel=0.02)
    # The scenario's design value: K_o,z x 5 cm (README; scenarios/contact.yaml).
    assert true_n[-1] == pytest.approx(10.0, rel=0.02)
    assert result.summary["contact_normal_force_target_N"] == pytest.approx(K_z * e_z,
                                                                            rel=1e-3)


# 3. The grasp's collision filter.

def _panda_missing() -> list[str]:
    """What the `robots` extra lacks here (the Panda's model and its mesh conversion)."""
    from diagrams.world.model_files import registry_packages

    missing = [m for m in ("trimesh", "collada", "fast_simplification")
               if importlib.util.find_spec(m) is None]
    return missing + ([] if "example-robot-data" in registry_packages()
                      else ["example-robot-data"])


_PANDA_MISSING = _panda_missing()


def _panda_world(monkeypatch, filtered: bool):
    """The Panda pair's world (diagrams.world.plant.add_plant) with a table under the box and a
    post poking into the box's bottom, at the scenario's initial state: (world, the scene
    graph's QueryObject). filtered=False builds it with filter_grasp_collisions a no-op."""
    import diagrams.world.plant as plant_module
    from pydrake.systems.framework import DiagramBuilder

    from diagrams.world.environment import Environment, EnvironmentBody
    from diagrams.scenario.fields import robot_of

    sc = _scenario("panda_position_only", PANDA_YAML)
    if not filtered:
        monkeypatch.setattr(plant_module, "filter_grasp_collisions",
                            lambda *args, **kwargs: None)
    env = Environment(bodies=[
        # The box (0.1 x 0.3 x 0.1 m at (0.55, 0, 0.30)) bottom at 0.249 after the preload:
        # above the table top (0.245).
        EnvironmentBody(name="table", size_m=[0.3, 0.2, 0.05], position_m=[0.55, 0.0, 0.22]),
        # 6 mm into the box's bottom, under its centre: the object-environment contact the
        # filter must keep.
        EnvironmentBody(name="post", size_m=[0.04, 0.04, 0.02], position_m=[0.55, 0.0, 0.245]),
    ])
    builder = DiagramBuilder()
    world = plant_module.add_plant(builder, robot_of(sc), sc.bushing, sc.plant, env)
    monkeypatch.undo()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = world.plant.GetMyMutableContextFromRoot(context)
    plant_module.set_initial_state(world, plant_context, sc.initial_state)
    query = world.scene_graph.get_query_output_port().Eval(
        world.scene_graph.GetMyContextFromRoot(context))
    return world, query


def _classify(world, inspector, id_a, id_b):
    """The kinds ('robot', 'object', 'environment') of the two geometries' bodies."""
    plant = world.plant
    robot = {int(i) for inst in world.robot_instances for i in plant.GetBodyIndices(inst)}
    env = {int(b.index()) for b in world.environment_bodies}

    def kind(g):
        body = int(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index())
        if body == int(world.object_body.index()):
            return "object"
        if body in robot:
            return "robot"
        assert body in env, f"geometry {inspector.GetName(g)} on an unexpected body"
        return "environment"
    return tuple(sorted((kind(id_a), kind(id_b))))


@pytest.mark.skipif(bool(_PANDA_MISSING),
                    reason=f"robots extra not installed (no {_PANDA_MISSING})")
def test_panda_grasp_collisions_are_filtered(monkeypatch):
    from pydrake.geometry import HydroelasticContactRepresentation

    forbidden = {("robot", "robot"), ("object", "robot")}

    # Without the filter the finger collision boxes overlap the box's end faces: the
    # check below would see them.
    world, query = _panda_world(monkeypatch, filtered=False)
    insp = query.inspector()
    raw = [_classify(world, insp, p.id_A, p.id_B) for p in query.ComputePointPairPenetration()]
    assert forbidden & set(raw), f"no robot-object overlap without the filter: {raw}"

    world, query = _panda_world(monkeypatch, filtered=True)
    insp = query.inspector()
    pairs = [_classify(world, insp, p.id_A, p.id_B)
             for p in query.ComputePointPairPenetration()]
    surfaces = [_classify(world, insp, s.id_M(), s.id_N()) for s in
                query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)]
    assert not forbidden & set(pairs), pairs
    assert not forbidden & set(surfaces), surfaces
    # The object still touches the environment (the post), through both queries; the
    # table under it is not touched.
    assert ("environment", "object") in pairs
    assert surfaces == [("environment", "object")]
    names = {insp.GetName(p.id_A) for p in query.ComputePointPairPenetration()} | {
        insp.GetName(p.id_B) for p in query.ComputePointPairPenetration()}
    assert "environment::post_collision" in names
    assert "environment::table_collision" not in names


@pytest.mark.parametrize("contact_model, duration", [(None, REST_S), ("point", 0.3)],
                         ids=["hydroelastic_with_fallback", "point"])
def test_robot_feels_no_contact_while_the_object_presses(contact_model, duration):
    """The humanoid has no robot collision geometry: the contact monitor's robot force
    stays 0 while the object presses on the table (a hydroelastic surface, or under
    `point` contact a point pair)."""
    sc, result = _press_force(contact_model=contact_model, duration=duration)
    log = result.log
    true_n, _ = _final_normal(log, sc)
    assert true_n[-1] > 5.0, "the object must touch the table"
    assert np.count_nonzero(log["object_contact_wrench_true"][:, 2]) > 0.5 * len(log["t"])
    assert np.max(np.abs(log["robot_contact_force_true"])) == 0.0
    assert result.summary["robot_contact_force_max_N"] == 0.0


# 4. Bad environment entries: exit 2, one line naming the field, nothing written.

BAD_ENVIRONMENTS = [
    # The sizes' bound is one range, [1 mm, 100 m] (not "> 0" first).
    ("size_negative", "bodies: [{size_m: [-0.1, 0.4, 0.05]}]",
     ["environment.bodies[0].size_m = [-0.1, 0.4, 0.05]", ">= 0.001 and <= 100 m"]),
    ("size_zero", "bodies: [{size_m: [0.8, 0.0, 0.05]}]",
     ["environment.bodies[0].size_m = [0.8, 0.0, 0.05]", ">= 0.001 and <= 100 m"]),
    ("size_two_numbers", "bodies: [{size_m: [0.8, 0.4]}]",
     ["environment.bodies[0].size_m", "3"]),
    ("contact_model_unknown", "contact_model: soft",
     ["environment.contact_model", "'soft'", "hydroelastic_with_fallback", "point"]),
    ("friction_negative", "bodies: [{friction: -0.2}]",
     ["environment.bodies[0].friction", "-0.2", ">= 0"]),
    ("friction_negative_second_body",
     "bodies: [{name: a}, {name: b, position_m: [0, 2, 0], friction: -1.0}]",
     ["environment.bodies[1].friction", ">= 0"]),
    ("compliance_unknown", "bodies: [{compliance: squishy}]",
     ["environment.bodies[0].compliance", "squishy", "compliant", "rigid"]),
    ("modulus_zero", "bodies: [{hydroelastic_modulus_Pa: 0.0}]",
     ["environment.bodies[0].hydroelastic_modulus_Pa", "> 0"]),
    ("modulus_negative", "bodies: [{hydroelastic_modulus_Pa: -1.0e7}]",
     ["environment.bodies[0].hydroelastic_modulus_Pa", "> 0"]),
    ("duplicate_names", "bodies: [{name: table}, {name: table, position_m: [0, 2, 0]}]",
     ["environment.bodies[1].name", "'table'", "twice"]),
    ("normal_zero", "normal: [0, 0, 0]", ["environment.normal", "non-zero"]),
]


def _write_scenario(tmp_path, name, environment_text):
    config = tmp_path / f"{name}.yaml"
    config.write_text(f"environment: {{{environment_text}}}\ntask: full_pose\n")
    return config


def _cli(tmp_path, config, capsys):
    from scripts import run_experiment

    out = tmp_path / "results"
    status = run_experiment.main(["--config", str(config), "--out", str(out), "--no-replay",
                                  "--no-progress", "--duration", "0.01"])
    return status, capsys.readouterr().err, out


def test_a_good_environment_file_loads(tmp_path):
    """The files below are well formed: only the bad value makes them fail."""
    config = _write_scenario(tmp_path, "good", "bodies: [{name: a}, {name: b, friction: 0.0,"
                             " compliance: rigid}], contact_model: point")
    [(name, sc)] = load_runs(config)
    assert name == "good" and [b.name for b in sc.environment.bodies] == ["a", "b"]
    assert sc.environment.contact_model == "point"


@pytest.mark.parametrize("case, text, words", BAD_ENVIRONMENTS,
                         ids=[c[0] for c in BAD_ENVIRONMENTS])
def test_bad_environment_is_refused(tmp_path, capsys, case, text, words):
    config = _write_scenario(tmp_path, case, text)
    status, err, out = _cli(tmp_path, config, capsys)
    assert status == 2, err
    assert err.startswith(f"error: scenario '{case}': "), err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    assert not out.exists(), "a refused scenario must write nothing"


# 5. The reference ramp (object_reference_step.ramp_duration_s).

def _pose(p, rpy_deg):
    q = RotationMatrix(RollPitchYaw(np.deg2rad(rpy_deg))).ToQuaternion().wxyz()
    return np.concatenate([np.asarray(p, float), q])


def _R(pose):
    q = np.asarray(pose[3:7], float)
    return RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()


def _angle(R):
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


@pytest.mark.parametrize("t0", [0.7, 0.0], ids=["delayed", "at_once"])
def test_pose_ramp(t0):
    from diagrams.experiment.build import pose_ramp

    duration = 1.3
    pose0 = _pose([0.0, 0.5, -0.4], [90.0, 0.0, 0.0])
    # A 60 deg turn about a skew world axis, and a 0.1 m move.
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    R_offset = RotationMatrix(Quaternion(np.concatenate(
        [[np.cos(np.pi / 6)], np.sin(np.pi / 6) * axis]))).matrix()
    R1 = R_offset @ _R(pose0)
    pose1 = np.concatenate([pose0[:3] + [0.06, -0.08, 0.0],
                            RotationMatrix(R1).ToQuaternion().wxyz()])
    traj = pose_ramp(pose0, pose1, t0, duration)

    def y(t):
        return traj.value(t).ravel()

    for t in [0.0, 0.3 * t0, t0]:
        assert np.allclose(y(t), pose0, atol=1e-12), t
    for t in [t0 + duration, t0 + duration + 0.01, t0 + duration + 5.0]:
        assert np.allclose(y(t), pose1, atol=1e-12), t
    mid = y(t0 + duration / 2)
    assert np.allclose(mid[:3], (pose0[:3] + pose1[:3]) / 2, atol=1e-12)
    # Position linear in time over the ramp.
    for a in [0.1, 0.25, 0.8]:
        assert np.allclose(y(t0 + a * duration)[:3], (1 - a) * pose0[:3] + a * pose1[:3],
                           atol=1e-12)
    # Unit quaternion everywhere (first-order hold between 10 ms knots: |q| >= cos(dθ/4)).
    for t in np.linspace(0.0, t0 + duration + 0.5, 377):
        assert abs(np.linalg.norm(y(t)[3:7]) - 1.0) < 1e-5, t
    # Slerp: halfway, half the angle about the same axis.
    R_mid = _R(mid) @ _R(pose0).T
    assert _angle(R_mid) == pytest.approx(np.pi / 6, abs=1e-9)
    assert np.allclose(R_mid @ R_mid, R_offset, atol=1e-9)
    assert _angle(_R(y(t0 + 0.25 * duration)) @ _R(pose0).T) == pytest.approx(
        np.pi / 12, abs=1e-4)


# 6. The slide: lag = (friction + B v) / K, friction = mu N.

# A shortened `slide`: the ramp starts once the press has settled (0.12 s) and moves
# 8 cm at 5 cm/s. The bar sticks until K lag reaches mu N (2.5 cm, 0.5 s), then slides;
# the second half of the ramp (1.1-1.9 s) is steady sliding.
SLIDE = {"time_s": 0.3, "ramp_duration_s": 1.6, "offset_m": [0.08, 0.0, 0.0],
         "duration_s": 2.0}


def _combined_friction(mu1, mu2):
    """Drake's combination of two Coulomb coefficients (CalcContactFrictionFromSurface-
    Properties): 2 mu1 mu2 / (mu1 + mu2)."""
    return 0.0 if mu1 + mu2 == 0 else 2 * mu1 * mu2 / (mu1 + mu2)


def test_slide_lag_matches_the_closed_form():
    def make():
        sc = _scenario("slide")
        step = sc.object_reference_step
        step.time_s = SLIDE["time_s"]
        step.ramp_duration_s = SLIDE["ramp_duration_s"]
        step.position_offset_m = list(SLIDE["offset_m"])
        return sc, SLIDE["duration_s"]
    sc, result = _cached(("slide_short",), make)
    log, summary = result.log, result.summary
    t = log["t"]
    offset = np.asarray(SLIDE["offset_m"], float)
    u = offset / np.linalg.norm(offset)
    v = np.linalg.norm(offset) / SLIDE["ramp_duration_s"]
    t1 = SLIDE["time_s"] + SLIDE["ramp_duration_s"]
    window = (t >= t1 - SLIDE["ramp_duration_s"] / 2) & (t <= t1)
    assert np.count_nonzero(window) > 100
    K = float(u @ np.asarray(sc.gains.K_o, float)[:3, :3] @ u)
    B = float(u @ np.asarray(sc.gains.B_o, float)[:3, :3] @ u)
    true = log["object_contact_wrench_true"][:, :3]
    n = np.asarray(sc.environment.normal, float) / np.linalg.norm(sc.environment.normal)

    # The reference moves at v over the window, and so does the object (steady sliding).
    slope = np.polyfit(t[window], log["object_pose_desired"][window, :3] @ u, 1)[0]
    assert slope == pytest.approx(v, rel=0.01)
    speed = float(np.mean(log["object_state_true"][window, 10:13] @ u))
    assert speed == pytest.approx(v, rel=0.1)

    friction = float(np.mean(-(true[window] @ u)))  # against the motion
    normal = float(np.mean(true[window] @ n))
    lag = float(np.mean((log["object_pose_desired"][window, :3]
                         - log["object_pose_estimated"][window, :3]) @ u))
    closed_form = (friction + B * v) / K
    assert lag == pytest.approx(closed_form, rel=0.10)
    # The damping term is not negligible here: the lag is not friction / K alone.
    assert abs(lag - friction / K) > 0.10 * lag

    # Coulomb: friction = mu N, mu combined from the object's and the table's.
    inspector = result.experiment.world.scene_graph.model_inspector()
    plant = result.experiment.world.plant
    [g] = plant.GetCollisionGeometriesForBody(result.experiment.world.object_body)
    mu_object = inspector.GetProximityProperties(g).GetProperty(
        "material", "coulomb_friction").dynamic_friction()
    mu_table = sc.environment.bodies[0].friction
    assert (mu_object, mu_table) == (0.5, 0.5)
    mu = _combined_friction(mu_object, mu_table)
    assert normal == pytest.approx(float(sc.gains.F_star[2]), rel=0.02)
    assert friction == pytest.approx(mu * normal, rel=0.10)

    # summary.json's slide entry agrees with this independent computation.
    slide = summary["slide"]
    assert slide["lag_m"] == pytest.approx(lag, rel=1e-9)
    assert slide["lag_closed_form_m"] == pytest.approx(closed_form, rel=1e-9)
    assert slide["friction_force_N"] == pytest.approx(friction, rel=1e-9)
    assert slide["speed_m_per_s"] == pytest.approx(v, rel=1e-12)
    assert slide["friction_coefficient"] == pytest.approx(mu, rel=0.10)


# 7. The contact figure: drawn for a run with an environment (and only then: see
# tests/test_figures.py), from the log and summary alone.

def test_contact_figure_is_drawn_for_a_contact_run(tmp_path):
    from diagrams.results.figures import make_all

    _, result = _press_force()
    written = [p.name for p in make_all(result, tmp_path)]
    assert "fig_contact.png" in written
    assert (tmp_path / "fig_contact.png").stat().st_size > 10_000
    assert "fig_response.png" not in written  # the free-object closed forms do not apply
