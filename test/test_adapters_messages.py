"""msg_adapters: conversions both ways and reason-coded refusals, without spinning."""
import math

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)

import msg_adapters as ma  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402


def test_stamp_round_trip():
    for t in (0.0, 1.5, 1_767_225_600.016667):
        assert abs(ma.stamp_to_seconds(ma.seconds_to_stamp(t)) - t) < 1e-6
    assert ma.seconds_to_stamp(0.9999999999).sec == 1
    with pytest.raises(ValueError):
        ma.seconds_to_stamp(float('nan'))


def test_joint_state_round_trip_and_lookup_by_name():
    msg = ma.joint_state_from_pan(12.5, -30.0, 3.25)
    assert msg.name == ['camera_pan'] and msg.header.frame_id == 'camera'
    assert math.isclose(msg.position[0], math.radians(12.5))
    r = ma.pan_from_joint_state(msg)
    assert math.isclose(r.pan_deg, 12.5) and math.isclose(r.velocity_deg_s, -30.0)
    assert math.isclose(r.stamp, 3.25)
    other = JointState(name=['tilt', 'camera_pan'], position=[0.3, math.radians(-4.0)])
    r = ma.pan_from_joint_state(other)
    assert math.isclose(r.pan_deg, -4.0) and r.velocity_deg_s is None


@pytest.mark.parametrize('msg, reason', [
    (JointState(name=['tilt'], position=[0.0]), 'unknown_joint'),
    (JointState(name=['camera_pan'], position=[]), 'wrong_size'),
    (JointState(name=['camera_pan'], position=[0.0], velocity=[0.0, 1.0]), 'wrong_size'),
    (JointState(name=['camera_pan'], position=[float('nan')]), 'non_finite'),
    (JointState(name=['camera_pan'], position=[0.0], velocity=[float('inf')]), 'non_finite'),
])
def test_joint_state_refusals(msg, reason):
    with pytest.raises(ma.AdapterError) as e:
        ma.pan_from_joint_state(msg)
    assert e.value.reason == reason


def test_game_state_round_trip_and_refusals():
    x = np.linspace(0, 1, 14)
    msg = ma.game_state_to_msg(x)
    assert msg.layout.dim[0].label == 'presence' and msg.layout.dim[0].size == 14
    np.testing.assert_array_equal(ma.game_state_from_msg(msg), x)
    bare = Float64MultiArray(data=list(x))          # no layout: accepted
    np.testing.assert_array_equal(ma.game_state_from_msg(bare), x)
    cases = [
        (Float64MultiArray(data=[0.0] * 13), 'wrong_size'),
        (Float64MultiArray(data=[0.0] * 13 + [float('nan')]), 'non_finite'),
    ]
    wrong = ma.game_state_to_msg(x)
    wrong.layout.dim[0].label = 'pixels'
    cases.append((wrong, 'bad_layout'))
    for m, reason in cases:
        with pytest.raises(ma.AdapterError) as e:
            ma.game_state_from_msg(m)
        assert e.value.reason == reason


def test_multiarray_layout_labels_and_round_trip():
    pi = np.random.default_rng(0).random((3, 305, 5))
    msg = ma.policy_to_msg(pi)
    assert [d.label for d in msg.layout.dim] == ['time', 'state', 'action']
    assert [d.stride for d in msg.layout.dim] == [3 * 305 * 5, 305 * 5, 5]
    np.testing.assert_array_equal(ma.array_from_multiarray(msg), pi)
    w = ma.weights_to_msg(np.arange(32.0))
    assert w.layout.dim[0].label == 'feature'
    np.testing.assert_array_equal(ma.array_from_multiarray(w), np.arange(32.0))
    bad = ma.policy_to_msg(pi)
    bad.layout.dim[1].stride = 7
    with pytest.raises(ma.AdapterError):
        ma.array_from_multiarray(bad)
    short = Float64MultiArray(data=[1.0, 2.0])
    short.layout.dim = [MultiArrayDimension(label='x', size=3, stride=3)]
    with pytest.raises(ma.AdapterError) as e:
        ma.array_from_multiarray(short)
    assert e.value.reason == 'wrong_size'


def test_trajectory_round_trip():
    pan = np.array([1.0, 2.0, 4.0])
    vel = np.array([60.0, 60.0, 120.0])
    msg = ma.trajectory_from_plan(10.0, pan, vel, 1 / 60, first_offset=1 / 60)
    assert msg.joint_names == ['camera_pan'] and len(msg.points) == 3
    p = ma.plan_from_trajectory(msg)
    np.testing.assert_allclose(p.pan_deg, pan)
    np.testing.assert_allclose(p.velocity_deg_s, vel)
    np.testing.assert_allclose(p.time_from_start, np.arange(1, 4) / 60, atol=1e-9)
    assert p.stamp == pytest.approx(10.0)


def test_diagnostics_build_and_read():
    s = ma.diagnostic_status('learner: aioc', 'warn', 'x', {'gap': 0.125, 'n': 3})
    arr = ma.diagnostic_array(5.0, [s])
    d = ma.diagnostics_to_dict(arr)['learner: aioc']
    assert d['level'] == 1 and d['gap'] == '0.125' and d['n'] == '3' and d['stamp'] == 5.0
    with pytest.raises(ValueError):
        ma.diagnostic_status('a', 'fatal', '', {})
