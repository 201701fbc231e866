"""Faults during a run (docs/faults.md "Robustness"): non-finite signals are caught and reported
with the logs so far, singular configurations stay bounded with an exact null space, torque
limits are counted, and the sensor-realism options behave as specified."""

import json

import numpy as np
import pytest

from diagrams.apps.run import simulate
from diagrams.scenario.fields import load_scenario
from scripts import run_experiment
from systems.closed_chain import annihilator
from systems.closed_chain_impedance_controller import ClosedChainImpedanceController
from tests.test_systems import _gains
from systems.faults import NonFiniteSignal
from systems.hand_wrench_sensor import HandWrenchSensor, SensorNoise
from systems.joint_state_sensor import JointStateSensor
from tests.test_systems import Q0, TYPES, Bench, estimator, kinematics  # noqa: F401


def test_nan_reaching_the_controller_is_named(kinematics, estimator, rng):  # noqa: F811
    b = Bench(kinematics, estimator, rng)
    f = b.f.copy()
    f[4] = np.nan
    b.ctrl.hand_wrench_input.FixValue(b.ctx, f)
    b.ctx.SetTime(1.25)
    with pytest.raises(NonFiniteSignal, match=r"hand_wrench_measured.*t = 1\.2500"):
        b.out("joint_torque_output")


def test_nan_in_the_arm_state_is_caught_before_drake(kinematics):  # noqa: F811
    kin, ctx = kinematics
    x = np.concatenate([Q0, np.zeros(14)])
    x[16] = np.inf
    kin.arm_state_input.FixValue(ctx, x)
    with pytest.raises(NonFiniteSignal, match="arm_state_measured"):
        kin.arm_kinematics_output.Eval(ctx)


def test_diverging_run_is_reported_and_its_logs_saved(tmp_path, capsys):
    """Bushing damping far beyond the explicit solver's limit: the state blows up within
    tens of ms; the run stops with the signal and time named, status 1, logs kept."""
    config = tmp_path / "unstable.yaml"
    config.write_text("bushing: {force_damping_N_s_per_m: [3000, 3000, 3000]}\n"
                      "duration_s: 0.5\n")
    status = run_experiment.main(["--config", str(config), "--out", str(tmp_path / "r"),
                                  "--no-replay", "--no-progress"])
    assert status == 1
    folder = tmp_path / "r" / "unstable"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["diverged"] is True
    assert "t = " in summary["diverged_reason"]
    assert summary["sim_time_s"] < 0.5
    log = np.load(folder / "log.npz")
    assert 0 < len(log["t"]) and np.all(np.isfinite(log["arm_state"]))
    assert "diverged" in capsys.readouterr().err


@pytest.mark.parametrize("projector", ["plain", "inertia_weighted"])
@pytest.mark.parametrize("q4", [0.0, 1e-4])
def test_singular_arm_stays_bounded_with_exact_null_space(kinematics, estimator, q4,  # noqa: F811
                                                          projector):
    """Both elbows straight (q4 = q11 = 0, arms hanging) is singular for the hands'
    motion along the arms. The damped primary term keeps qdd* bounded; the null-space
    projector stays exact, so changing the secondary task cannot disturb the primary."""
    q = np.zeros(14)
    q[[3, 10]] = q4
    rng = np.random.default_rng(3)
    b = Bench(kinematics, estimator, rng, q=q, v=np.zeros(14), projector=projector)
    undamped = b.out("joint_acceleration_output").copy()
    b.ctrl = ClosedChainImpedanceController("two_hands", b.task, _gains(), 14,
                                            projector=projector, primary_damping=0.05)
    b.ctx = b.ctrl.CreateDefaultContext()
    b.fix()
    qdd1 = b.out("joint_acceleration_output").copy()
    assert np.all(np.isfinite(qdd1)) and np.linalg.norm(qdd1) < 1e4
    if q4 > 0:  # near (not at) the singularity the undamped inverse blows up
        assert np.linalg.norm(undamped) > 10 * np.linalg.norm(qdd1)
    b.q_des = b.q_des + rng.normal(size=14)
    b.fix()
    qdd2 = b.out("joint_acceleration_output")
    E = annihilator("two_hands", b.task, b.est.G, b.est.r)
    np.testing.assert_allclose(E @ b.kin.J @ (qdd2 - qdd1), 0, atol=1e-8)
    assert np.linalg.norm(qdd2 - qdd1) > 1e-3


def test_torque_limit_saturates_and_is_counted():
    sc = load_scenario("paper_position_only")
    sc.torque_limit_N_m = 30.0
    r = simulate(sc, duration_s=0.1, progress=False)
    tau = r.log["joint_torque_commanded"]
    assert np.abs(tau).max() <= 30.0 + 1e-9
    assert r.summary["torque_saturated_ticks"] > 0
    assert r.summary["torque_saturated_ticks"] == int(np.sum(np.any(np.abs(tau) >= 30.0 - 1e-9,
                                                                  axis=1)))


def test_wrench_low_pass_filter_one_step(world_context):
    world, pc = world_context
    h, fc = 5e-4, 50.0
    noise = SensorNoise(wrench_filter_cutoff_hz=fc)
    sensor = HandWrenchSensor(world.plant, world.bushings, TYPES, noise, h, backend="drake")
    ctx = sensor.CreateDefaultContext()
    X = world.plant.EvalBodyPoseInWorld(pc, world.object_body)
    from pydrake.math import RigidTransform

    world.plant.SetFreeBodyPose(pc, world.object_body,
                                RigidTransform(X.rotation(), X.translation() + [1e-3, 0, 0]))
    sensor.plant_state_input.FixValue(ctx, world.plant.GetPositionsAndVelocities(pc))
    raw = HandWrenchSensor(world.plant, world.bushings, TYPES,
                           backend="drake").true_wrench(pc)
    y0 = np.zeros(12)
    ctx.SetDiscreteState(y0)
    a = 1 - np.exp(-2 * np.pi * fc * h)
    np.testing.assert_allclose(sensor.hand_wrench_output.Eval(ctx), y0 + a * (raw - y0))
    y1 = sensor.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value()
    np.testing.assert_allclose(y1, a * raw)


def test_joint_velocity_noise_is_seeded_with_the_given_std():
    s = JointStateSensor(14, 0.05, seed=4, period_s=1e-3)
    ctx = s.CreateDefaultContext()
    x = np.concatenate([np.ones(14), np.zeros(14)])
    s.arm_state_input.FixValue(ctx, x)
    out = []
    for k in range(300):
        ctx.SetTime(k * 1e-3)
        out.append(s.arm_state_output.Eval(ctx).copy())
    out = np.array(out)
    np.testing.assert_array_equal(out[:, :14], 1.0)  # positions untouched
    assert np.std(out[:, 14:]) == pytest.approx(0.05, rel=0.1)
    ctx.SetTime(0.0)
    np.testing.assert_array_equal(s.arm_state_output.Eval(ctx), out[0])


def test_wrong_believed_mass_offsets_the_object_by_delta_m_g_over_K():
    """Believing 3 kg for the 2 kg object, the estimate (18) sees +1 kg g upward as an
    external force; the object impedance then settles 9.81 / K_o,z = 49 mm higher."""
    sc = load_scenario("paper_position_only")
    sc.controller_object_mass_kg = 3.0
    sc.joint_targets_deg = {}
    r = simulate(sc, duration_s=2.0, progress=False)
    z = r.log["object_pose_estimated"][:, 2]
    expected = 1.0 * 9.81 / 200.0
    assert z[-1] - z[0] == pytest.approx(expected, rel=0.03)
