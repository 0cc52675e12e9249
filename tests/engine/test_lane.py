"""The compiled stepping lane (cam_cosim.engine.lane) against the Python Jacobi loop: the same runs,
bit for bit, the same stops and the same errors, on native FMUs.

Every test runs one system twice, with the lane (the default for all-native systems) and with
``JacobiAlgorithm.use_lane = False`` (the Python loop), and compares everything.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

import cam_cosim
from cosim_testkit import lane_spy
from cam_cosim.engine import algorithm, lane
from cam_cosim.fmi import native_build

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not native_build.native_available(),
                       reason="no C compiler: no native FMUs and no lane here"),
]

TWO_PIDS = """
[simulation]
stop = {stop}
step = 1e-4
fmus = "native"
{grid}

[instances.a]
fmu = "pid"
parameters = {{ kp = 3.0, ki = 1.0, kd = 0.1 }}

[instances.b]
fmu = "pid"
parameters = {{ kp = 2.0, ki = 0.5, kd = 0.05 }}
rate = 3

[[connections]]
from = "a.tau"
to = "b.q"
gain = 0.5
offset = 0.01

[[connections]]
from = "b.tau"
to = "a.q"
gain = 0.9

[record]
variables = ["a.tau", "b.tau", "a.kp"]
interval = {interval}

[[events]]
time = 0.2
set = "a.q_ref"
value = 1.0

[[events]]
time = 0.1505
set = "{event_target}"
value = {event_value}
"""


def _scenario(tmp_path, stop=0.5, interval="1e-3", grid="", event_target="b.q_ref",
              event_value="-0.5"):
    path = tmp_path / "two_pids.toml"
    path.write_text(textwrap.dedent(TWO_PIDS.format(stop=stop, interval=interval, grid=grid,
                                                    event_target=event_target,
                                                    event_value=event_value)))
    return cam_cosim.load_scenario(path)


def _both(scenario, monkeypatch, **kwargs):
    used = lane_spy(monkeypatch)
    fast = cam_cosim.run(scenario, **kwargs)
    monkeypatch.setattr(algorithm.JacobiAlgorithm, "use_lane", False)
    slow = cam_cosim.run(scenario, **kwargs)
    monkeypatch.setattr(algorithm.JacobiAlgorithm, "use_lane", True)
    assert used and all(used), "the lane was not used for the all-native system"
    return fast, slow


def _same(a, b):
    assert a.data.dtype.names == b.data.dtype.names
    for name in a.data.dtype.names:
        np.testing.assert_array_equal(a.data[name], b.data[name], err_msg=name)
    assert a.complete == b.complete


def test_the_lane_gives_the_python_loops_bits_with_rates_gains_and_events(
        tmp_path, monkeypatch, session_cache):
    fast, slow = _both(_scenario(tmp_path), monkeypatch)
    _same(fast, slow)
    assert fast.complete and len(fast.data) == 501
    assert np.max(np.abs(fast.data["a.tau"])) > 0.1


@pytest.mark.parametrize("interval", ["1e-4", "7e-4"])
def test_every_recording_interval_gives_the_same_rows(tmp_path, monkeypatch, session_cache,
                                                      interval):
    fast, slow = _both(_scenario(tmp_path, stop=0.25, interval=interval), monkeypatch)
    _same(fast, slow)


def test_on_the_nanosecond_grid_too(tmp_path, monkeypatch, session_cache):
    fast, slow = _both(_scenario(tmp_path, grid='time_grid = "nanoseconds"'), monkeypatch)
    _same(fast, slow)


def test_a_stop_that_does_not_fall_on_a_slow_instances_step(tmp_path, monkeypatch,
                                                           session_cache):
    # 0.1001 s is 1001 base steps: b (rate 3) takes a shortened last step.
    fast, slow = _both(_scenario(tmp_path, interval="1e-4"), monkeypatch, stop=0.1001)
    _same(fast, slow)


UNSTABLE_ARM = """
[simulation]
stop = 0.5
step = 1e-4
fmus = "native"

[instances.arm]
fmu = "manipulator"
parameters = { rigid = 1, u_max = 1e300 }

[instances.ref]
fmu = "joint_reference"
parameters = { mode = 0, q0 = 0.0, qf = 1.0, t_step = 0.0 }

[instances.ctrl]
fmu = "pid"
parameters = { kp = 1e290, ki = 0.0, kd = 0.0, tau_max = 1e300 }

[[connections]]
from = "ref.q_ref"
to = "ctrl.q_ref"

[[connections]]
from = "arm.q1"
to = "ctrl.q"

[[connections]]
from = "ctrl.tau"
to = "arm.u1"

[record]
variables = ["arm.q1", "ctrl.tau"]
interval = 1e-3
"""


def test_an_fmu_error_in_the_lane_is_the_python_loops_error(tmp_path, monkeypatch,
                                                            session_cache):
    path = tmp_path / "unstable.toml"
    path.write_text(UNSTABLE_ARM)
    fast, slow = _both(cam_cosim.load_scenario(path), monkeypatch)
    assert not fast.complete and not slow.complete
    _same(fast, slow)
    assert str(fast.error) == str(slow.error)
    assert "'arm'" in str(fast.error) and "non-finite" in str(fast.error)


def test_the_plan_layout_matches_the_library():
    lib = lane.lane_library()
    assert lib is not None
    assert lib.lane_plan_size() == __import__("ctypes").sizeof(lane._LanePlan)


def test_cam_cosim_lane_0_turns_it_off(monkeypatch):
    monkeypatch.setenv("CAM_COSIM_LANE", "0")
    assert not lane.lane_enabled()
    monkeypatch.setenv("CAM_COSIM_LANE", "1")
    assert lane.lane_enabled()
