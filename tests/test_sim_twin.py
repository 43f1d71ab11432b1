"""Physics of the twin: holder, gravity, release disturbance, momentum, clocks, servo models."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from jamicbot.clock import VirtualClock, WallClock
from jamicbot.sim import Twin
from jamicbot.sim.model import mjcf
from jamicbot.sim.servo import ServoBank
from jamicbot.rig.schema import ServoModelCfg

from .sim_helpers import bench_rig

P_REL = (0.004, -0.002, 0.006)  # N s
L_REL = (0.0003, 0.0006, -0.0002)  # N m s about the base com


def _released(rig, clock=None, t_drop=0.1):
    clock = clock or VirtualClock()
    twin = Twin(rig, clock)
    twin.schedule_drop_start(t_drop)
    clock.sleep_until(t_drop)
    twin.command_release(t_drop)
    clock.sleep_until(twin.release_time)
    twin.sync()
    return twin, clock


def test_model_has_the_rig_mass_properties():
    rig = bench_rig()
    twin = Twin(rig, VirtualClock())
    m = twin.model
    assert m.body_mass[twin.tm.base_body] == pytest.approx(rig.base.mass)
    assert m.body_mass[list(twin.tm.link_bodies)].sum() == pytest.approx(sum(j.link.mass for j in rig.arm.joints))
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert 'fullinertia' in mjcf(rig)


def test_holder_holds_the_base_under_gravity():
    rig = bench_rig()
    clock = VirtualClock()
    twin = Twin(rig, clock)
    start = twin.truth()
    twin.set_joint_goals([0.8, 0.6, 0.4])  # the arm moves while held
    clock.advance(1.0)
    tr = twin.truth()
    assert tr.held and tr.gravity
    assert np.linalg.norm(tr.base_t - start.base_t) < 2e-4  # m: the weld sags < 0.2 mm
    assert np.linalg.norm(tr.base_v) < 1e-3
    assert np.abs(np.linalg.norm(tr.q - start.q)) > 0.5  # the arm did move


def test_gravity_off_after_drop_start_and_free_fall_free_after_release():
    rig = bench_rig(release={"linear_momentum": (0.0, 0.0, 0.0), "angular_momentum": (0.0, 0.0, 0.0)})
    twin, clock = _released(rig)
    assert twin.model.opt.gravity.tolist() == [0.0, 0.0, 0.0]
    a = twin.truth()
    assert not a.gravity and not a.held
    clock.advance(1.0)
    b = twin.truth()
    # no gravity, no disturbance: the centre of mass stays put (< 1 um in 1 s)
    assert np.linalg.norm(b.com - a.com) < 1e-6


def test_release_gives_the_configured_system_momentum():
    rig = bench_rig(release={"linear_momentum": P_REL, "angular_momentum": L_REL})
    clock = VirtualClock()
    twin = Twin(rig, clock)
    twin.set_joint_goals([1.0, 0.5, 0.5])  # the arm is moving when the holder opens
    twin.schedule_drop_start(0.05)
    twin.command_release(0.05)
    clock.sleep_until(twin.release_time)
    tr = twin.truth(twin.release_time)
    assert not tr.held and np.linalg.norm(tr.qd) > 0.1
    # angular momentum about the base's com from the one about the system's com
    base_com = tr.base_R @ np.asarray(rig.base.com) + tr.base_t
    L_base = tr.angular_momentum + np.cross(tr.com - base_com, tr.linear_momentum)
    np.testing.assert_allclose(tr.linear_momentum, P_REL, rtol=0, atol=1e-6 * np.linalg.norm(P_REL))
    np.testing.assert_allclose(L_base, L_REL, rtol=0, atol=1e-6 * np.linalg.norm(L_REL))
    # independent check against MuJoCo's own subtree momentum
    d = twin._scratch
    mujoco.mj_comVel(twin.model, d)
    mujoco.mj_subtreeVel(twin.model, d)
    b = twin.tm.base_body
    M = twin.model.body_subtreemass[b]
    np.testing.assert_allclose(M * d.subtree_linvel[b], tr.linear_momentum, atol=1e-12)
    np.testing.assert_allclose(d.subtree_angmom[b], tr.angular_momentum, atol=1e-12)


def test_momentum_is_conserved_in_the_drop_window_while_the_arm_moves():
    rig = bench_rig(release={"linear_momentum": P_REL, "angular_momentum": L_REL})
    twin, clock = _released(rig)
    h0 = twin.truth()
    lin, ang, speeds = [], [], []
    for goal in ([1.2, 0.9, 0.2], [-1.0, -0.6, 2.2], [0.4, 1.3, 0.0]):
        twin.set_joint_goals(goal)
        for _ in range(40):
            clock.advance(0.01)
            tr = twin.truth()
            lin.append(tr.linear_momentum - h0.linear_momentum)
            ang.append(tr.angular_momentum - h0.angular_momentum)
            speeds.append(np.abs(tr.qd).max())
    assert max(speeds) > 3.0  # rad/s: the arm really moves
    # RK4 at 1 ms: measured drift ~8e-8 N s and ~8e-9 N m s (4th order: halves of dt give ~30x less)
    assert np.abs(lin).max() < 1e-6
    assert np.abs(ang).max() < 1e-7


def test_virtual_and_wall_clock_give_the_same_trajectory():
    rig = bench_rig(release={"linear_momentum": P_REL, "angular_momentum": L_REL})
    # commands mid-frame (rc frames of 20 ms) so wall-clock jitter cannot move their effect
    script = [(0.05, "drop"), (0.07, "release"), (0.13, [0.9, 0.5, 0.6]), (0.29, [-0.4, 0.2, 1.5])]
    end = 0.45

    def run(clock):
        twin = Twin(rig, clock)
        for dt, what in script:
            clock.sleep_until(twin.t0 + dt)
            if what == "drop":
                twin.schedule_drop_start(twin.t0 + dt)
            elif what == "release":
                twin.command_release(twin.t0 + dt)
            else:
                twin.set_joint_goals(what)
        clock.sleep_until(twin.t0 + end)
        return [twin.truth(twin.t0 + s) for s in (0.2, 0.3, 0.44)]

    fast = run(VirtualClock(100.0))
    real = run(WallClock())
    for a, b in zip(fast, real):
        np.testing.assert_allclose(a.q, b.q, atol=1e-12)
        np.testing.assert_allclose(a.base_R, b.base_R, atol=1e-12)
        np.testing.assert_allclose(a.base_t, b.base_t, atol=1e-12)
        assert a.held == b.held


def test_history_answers_past_times_and_refuses_older_ones():
    rig = bench_rig()
    clock = VirtualClock()
    twin = Twin(rig, clock)
    twin.set_joint_goals([1.0, 0.0, 1.0])
    clock.advance(0.3)
    mid = twin.truth(0.15)
    assert mid.t == pytest.approx(0.15)
    clock.advance(1.0)
    assert twin.truth(1.0).t == pytest.approx(1.0)
    with pytest.raises(ValueError, match="older than"):
        twin.truth(0.15)


def test_servo_rc_latency_frames_deadband_and_torque_limit():
    cfg = ServoModelCfg(kind="rc")
    s = ServoBank(cfg, np.array([[-2.0, 2.0]]), np.array([0.0]), t0=0.0)
    assert s.effective_time(0.001) == pytest.approx(0.02 + cfg.latency)  # waits for the next 20 ms frame
    s.command(0.001, np.array([1.0]))
    assert s.torque(0.02, np.array([0.0]), np.array([0.0]))[0] == 0.0  # not yet arrived
    tau = s.torque(0.02 + cfg.latency, np.array([0.0]), np.array([0.0]))[0]
    assert tau == pytest.approx(cfg.max_torque)  # kp * 1 rad = 4 N m, clipped to stall torque
    half = s.torque(1.0, np.array([0.0]), np.array([cfg.max_speed / 2]))[0]
    assert half == pytest.approx(cfg.max_torque / 2)  # DC motor envelope
    assert s.torque(1.0, np.array([0.0]), np.array([cfg.max_speed]))[0] == pytest.approx(0.0)
    assert s.torque(1.0, np.array([1.0 - 0.6 * cfg.deadband]), np.array([0.0]))[0] == 0.0  # deadband


def test_servo_bus_is_immediate_and_fine():
    cfg = ServoModelCfg(kind="bus")
    assert cfg.frame_period == 0 and cfg.deadband == 0 and cfg.latency < 0.005
    s = ServoBank(cfg, np.array([[-2.0, 2.0]]), np.array([0.0]), t0=0.0)
    assert s.effective_time(0.0123) == pytest.approx(0.0123 + cfg.latency)
    s.command(0.0, np.array([0.01]))
    tau = s.torque(cfg.latency, np.array([0.0]), np.array([0.0]))[0]
    assert tau == pytest.approx(cfg.kp * round(0.01 / cfg.resolution) * cfg.resolution)


def test_servo_kind_defaults_can_be_overridden():
    assert ServoModelCfg(kind="bus", latency=0.01).latency == 0.01
    assert ServoModelCfg(kind="rc").frame_period == 0.02
