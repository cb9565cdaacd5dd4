"""The 6-DOF aircraft in Rerun (rlpilot.viz.attitude3d, rlpilot.viz.sixdof): the body's
attitude, the path and the ghost written into a real .rrd and read back with rerun's reader;
the layout. No process and no viewer is started."""

from __future__ import annotations

import argparse
import math
import uuid
from types import SimpleNamespace

import numpy as np
import pytest

from rlpilot import viz
from rlpilot.viz import attitude3d as a3

DT = 0.02
DEG = 180.0 / math.pi


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    viz.add_rerun_arguments(p)
    return p.parse_args(list(argv))


def _matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body -> NED, written out here (not the module's): R_z(psi) R_y(theta) R_x(phi)."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct]])


def _quat_to_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("phi,theta,psi", [(0.0, 0.0, 0.0), (30.0, 0.0, 0.0), (0.0, 10.0, 0.0),
                                           (0.0, 0.0, 90.0), (-30.0, 5.0, 135.0), (20.0, 3.0, -170.0)])
def test_quaternion_is_the_zyx_rotation_body_to_ned(phi, theta, psi):
    f, t, p = np.radians([phi, theta, psi])
    q = a3.quaternion_zyx(f, t, p)
    assert q.shape == (4,) and abs(np.linalg.norm(q) - 1.0) < 1e-12
    np.testing.assert_allclose(_quat_to_matrix(q), _matrix(f, t, p), atol=1e-12)
    np.testing.assert_allclose(a3.rotation_matrix_zyx(f, t, p), _matrix(f, t, p), atol=1e-12)


def test_quaternion_signs_a_pilot_knows():
    # 30° right bank: the right wing (body +y) points down (NED +z); 10° nose up: the nose up (−z)
    r = _quat_to_matrix(a3.quaternion_zyx(math.radians(30), 0.0, 0.0))
    assert r[:, 1] @ np.array([0, 0, 1.0]) == pytest.approx(math.sin(math.radians(30)))
    r = _quat_to_matrix(a3.quaternion_zyx(0.0, math.radians(10), 0.0))
    assert r[:, 0][2] == pytest.approx(-math.sin(math.radians(10)))
    r = _quat_to_matrix(a3.quaternion_zyx(0.0, 0.0, math.radians(90)))  # heading east
    np.testing.assert_allclose(r[:, 0], [0, 1, 0], atol=1e-12)


def test_aircraft_shape_from_the_span():
    c, h, colors = a3.aircraft_boxes(15.47, 1.211)
    assert c.shape == h.shape == (5, 3) and len(colors) == 5
    lo, hi = c - h, c + h
    assert lo[:, 1].min() == pytest.approx(-15.47 / 2) and hi[:, 1].max() == pytest.approx(15.47 / 2)
    assert c[1, 1] < 0 < c[2, 1] and colors[1] == a3.LEFT_RGB and colors[2] == a3.RIGHT_RGB  # port red
    assert lo[4, 2] < lo[0, 2]  # the fin stands above the fuselage (−z is up)
    assert hi[0, 0] > 0 > lo[0, 0]  # the c.g. inside the fuselage
    with pytest.raises(ValueError, match="span and a chord"):
        a3.aircraft_boxes(0.0, 1.0)


def _sim_frame(k: int) -> SimpleNamespace:
    t = k * DT
    return SimpleNamespace(
        k=k, t_s=t, phi_rad=math.radians(-30.0) * min(1.0, t), theta_rad=math.radians(3.0), psi_rad=0.01 * k,
        p_rad_s=0.1, q_rad_s=0.02, r_rad_s=-0.03, airspeed_m_s=50.0 + 0.1 * k, alpha_rad=0.05,
        beta_rad=0.001 * k, north_m=1.0 * k, east_m=0.5 * k, alt_m=0.2 * k, lat_deg=47.0, lon_deg=8.0,
        aileron=0.01 * k, elevator=-0.1, throttle=0.6, rudder=0.02, aileron_cmd=0.0, elevator_cmd=0.0,
        throttle_cmd=0.0, rudder_cmd=0.0, elevator_rad=math.radians(-1.5))


def _ap_frame(k: int, mode: str = "GUIDED", armed: bool = True) -> SimpleNamespace:
    t = k * DT
    return SimpleNamespace(
        t_s=t, mode=mode, armed=armed, latency_ms=0.2, phi_rad=math.radians(-29.0), theta_rad=math.radians(2.5),
        psi_rad=0.01 * k, airspeed_m_s=50.2, phi_goal_rad=math.radians(-30.0), theta_goal_rad=math.radians(3.0),
        airspeed_goal_m_s=55.0, aileron_cmd=0.1, elevator_cmd_rad=math.radians(-3.0), throttle_cmd=0.7,
        rudder_cmd=0.05, policy_raw=np.array([0.1, -0.2, 0.3, 0.05]),
        obs=np.arange(5, dtype=float) + k)


def test_sim_and_autopilot_log_body_path_and_ghost_into_one_rrd(tmp_path):
    from rlpilot.viz.reader import blueprint_views, read_entity, recordings_in

    rid = f"test-{uuid.uuid4()}"
    sim_p, ap_p = tmp_path / "sitl.rrd", tmp_path / "autopilot.rrd"
    sim = viz.open_recording(_args("--rerun-save", str(sim_p), "--recording-id", rid), "sitl")
    ap = viz.open_recording(_args("--rerun-save", str(ap_p), "--recording-id", rid), "autopilot")
    sim_sink = sim.sim_frame_sink(False, True, attitude3d=True, span_m=15.47, chord_m=1.211, path_every=5)
    ap_sink = ap.autopilot_frame_sink(policy_modes=("GUIDED",), mode_labels={"GUIDED": "GUIDED: policy"},
                                      obs_names=[f"o{i}" for i in range(5)], airspeed=True, attitude3d=True)
    n = 101
    for k in range(n):
        sim_sink(_sim_frame(k))
        ap_sink(_ap_frame(k, "GUIDED" if k < 60 else "FBWA" if k < 100 else "MANUAL"))
    sim.close()
    ap.close()
    for p in (sim_p, ap_p):
        assert recordings_in(p) == [("rlpilot", rid)]
        # neither process was told a layout: the 6-DOF one went with the first flush
        assert any("Flight path (north, east, altitude)" in v for v in blueprint_views(p))

    t_exp = np.arange(n) * DT
    body = read_entity(sim_p, a3.BODY)
    t, q = body["Transform3D:quaternion"]
    np.testing.assert_allclose(t, t_exp, atol=1e-9)
    heading = read_entity(sim_p, a3.AIRCRAFT)
    t_h, q_h = heading["Transform3D:quaternion"]
    np.testing.assert_allclose(t_h, t_exp, atol=1e-9)
    for k in (0, 25, 100):  # body -> NED: the heading frame's yaw, then the body's pitch and roll
        f = _sim_frame(k)
        r = _quat_to_matrix(q_h[k][0]) @ _quat_to_matrix(q[k][0])
        np.testing.assert_allclose(r, _matrix(f.phi_rad, f.theta_rad, f.psi_rad), atol=1e-6)
    _, boxes = body["Boxes3D:half_sizes"]
    np.testing.assert_allclose(boxes[0], a3.aircraft_boxes(15.47, 1.211)[1], rtol=1e-6)

    t, tr = heading["Transform3D:translation"]
    np.testing.assert_allclose(t, t_exp, atol=1e-9)
    np.testing.assert_allclose(np.array([r[0] for r in tr]), np.column_stack(
        [t_exp / DT, 0.5 * t_exp / DT, -0.2 * t_exp / DT]), atol=1e-4)  # NED: z = −alt

    path = read_entity(sim_p, a3.PATH)
    t, strips = path["LineStrips3D:strips"]
    assert len(strips) == 20  # a segment every 5 frames, from the previous path point
    np.testing.assert_allclose(t, t_exp[5::5], atol=1e-9)
    np.testing.assert_allclose(strips[0][0], [[0, 0, 0], [5, 2.5, -1.0]], atol=1e-5)
    np.testing.assert_allclose(strips[-1][0][1], [100, 50, -20], atol=1e-4)
    assert path["LineStrips3D:colors"][1]  # the path's style, static

    _, vc = read_entity(sim_p, a3.WORLD)["ViewCoordinates:xyz"]
    assert vc[0] == [list(rr_frd())]  # NED stated as FRD

    ghost = read_entity(ap_p, a3.GHOST)
    t, q = ghost["Transform3D:quaternion"]
    np.testing.assert_allclose(t, t_exp, atol=1e-9)
    f = _ap_frame(40)
    r = _quat_to_matrix(q_h[40][0]) @ _quat_to_matrix(q[40][0])  # in the heading frame the sitl logs
    np.testing.assert_allclose(r, _matrix(f.phi_goal_rad, f.theta_goal_rad, _sim_frame(40).psi_rad),
                               atol=1e-6)  # goal roll and pitch, the aircraft's yaw
    f = _ap_frame(100)  # MANUAL: no target, the ghost on the attitude received
    r = _quat_to_matrix(q_h[100][0]) @ _quat_to_matrix(q[100][0])
    np.testing.assert_allclose(r, _matrix(f.phi_rad, f.theta_rad, _sim_frame(100).psi_rad), atol=1e-6)
    assert ghost["Boxes3D:fill_mode"][1][0] != body["Boxes3D:fill_mode"][1][0]  # wireframe vs solid
    assert not read_entity(ap_p, a3.BODY)  # the ghost's process logs no body

    d = viz.read_recording(sim_p)
    np.testing.assert_allclose(d[viz.SIM_PHI][1][50], _sim_frame(50).phi_rad * DEG)
    np.testing.assert_allclose(d[viz.SIM_AILERON][1], 0.01 * np.arange(n))
    np.testing.assert_allclose(d[viz.SIM_THROTTLE][1], 60.0)
    np.testing.assert_allclose(d[viz.SIM_ELEVATOR][1], -1.5)
    d = viz.read_recording(ap_p)
    np.testing.assert_allclose(d[viz.AP_PHI_GOAL][1], -30.0)
    np.testing.assert_allclose(d[viz.AP_ROLL_ERROR][1], -1.0)
    np.testing.assert_allclose(d[viz.AP_AIRSPEED_GOAL][1], 55.0)
    np.testing.assert_allclose(d[viz.AP_THROTTLE_CMD][1], 70.0)
    np.testing.assert_allclose(d[viz.AP_RUDDER_CMD][1], 0.05)
    np.testing.assert_allclose(d[viz.AP_ELEVATOR_CMD][1], -3.0)
    t, raw = d["autopilot/policy_raw/aileron"]  # only while the policy flies (GUIDED)
    assert len(t) == 60 and np.allclose(raw, 0.1)
    assert len(d[viz.policy_obs_path("o4")][0]) == 60
    assert d[viz.AP_MODE][1] == ["GUIDED: policy", "FBWA", "MANUAL"]
    np.testing.assert_allclose(d[viz.AP_MODE_NUMBER][1], [15.0] * 60 + [5.0] * 40 + [0.0])


def rr_frd():
    import rerun as rr

    return rr.ViewCoordinates.FRD.as_arrow_array().to_pylist()[0]


def test_the_6dof_layout_has_the_3d_views_and_the_series(tmp_path):
    from rlpilot.viz.reader import blueprint_views

    path = tmp_path / "a.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path)), "demo")
    rec.set_layout(attitude3d=True, policy=False, figures=True)
    rec.close()
    (views,) = blueprint_views(path)
    for name in ("Attitude: aircraft, target ghost (orange), path", "Flight path (north, east, altitude)",
                 "Roll φ: truth, received, goal (deg)", "Pitch θ: truth, received, goal (deg)",
                 "Airspeed: truth, received, goal (m/s)", "Aileron, rudder: servo and command (norm, −1…1)",
                 "Elevator: command vs servo (deg)",
                 "Throttle: command vs engine (%)", "Step response"):
        assert name in views, name
    assert "Policy inputs (observation, GUIDED)" not in views  # no policy, no empty panel


def test_the_pose_buffers_cost_nothing_until_sent():
    p = a3.Pose3D(path_every=3)
    for k in range(7):
        p.add(k * DT, None, 0.0, 0.0, 0.0, float(k), 0.0, 0.0)
    assert len(p.times) == 7 and len(p._segs) == 2  # segments at frames 3 and 6
    with pytest.raises(ValueError, match="path_every"):
        a3.Pose3D(path_every=0)


def test_the_screenshot_tool_refuses_a_recording_without_the_3d_view(tmp_path):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "viz_screenshot", Path(__file__).resolve().parents[1] / "tools" / "viz_screenshot.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    pitch, six = tmp_path / "pitch.rrd", tmp_path / "six.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(pitch)), "sitl")
    rec.log_sim(0.0, 0.01, 0.0, 0.0)
    rec.close()
    assert len(tool.missing_3d(str(pitch))) == 6
    assert tool.main([str(pitch), str(tmp_path / "x.png"), "--check-3d"]) == 1 and not (tmp_path / "x.png").exists()
    sim = viz.open_recording(_args("--rerun-save", str(six), "--recording-id", "r"), "sitl")
    sink = sim.sim_frame_sink(False, attitude3d=True)
    ap = sim.autopilot_frame_sink(attitude3d=True)  # one stream here: both parts in one file
    for k in range(12):
        sink(_sim_frame(k))
        ap(_ap_frame(k))
    sim.close()
    assert tool.missing_3d(str(six)) == []
