"""The animation: the drawn geometry is the models', and the command checks its input."""

from __future__ import annotations


import math
import os

import numpy as np
import pytest
from matplotlib import animation as mpl_animation
from PIL import Image

from cam_cosim.cli import main
from cam_cosim.errors import UsageError
from cam_cosim.output import animation as an
from cam_cosim_fmus.models import aerial_manipulator as am
from cam_cosim_fmus.models import cable_manipulator as cm

GEO = an.Geometry(rotor_arm=0.25, l1=0.2, l2=0.15, mount=(0.02, 0.0, -0.05))


def test_level_at_the_origin_the_rotors_sit_on_the_diagonals_and_the_arm_hangs():
    rotors, arm = an.vehicle_points((0, 0, 0, 0, 0, 0), (0.0, 0.0), GEO)
    a = 0.25 / math.sqrt(2)
    # rotor 1 rear left, 2 rear right, 3 front right, 4 front left (x forward, y left)
    np.testing.assert_allclose(rotors, [[-a, a, 0], [-a, -a, 0], [a, -a, 0], [a, a, 0]],
                               atol=1e-15)
    np.testing.assert_allclose(arm, [[0.02, 0, -0.05], [0.02, 0, -0.25], [0.02, 0, -0.40]],
                               atol=1e-15)


def test_the_end_effector_is_the_arm_models_carried_by_the_body():
    rng = np.random.default_rng(3)
    arm_p = cm.ArmParameters(l1=GEO.l1, l2=GEO.l2, lc1=0.1, lc2=0.07)
    for _ in range(20):
        pose = rng.uniform(-1, 1, 6)
        q = rng.uniform(-2, 2, 2)
        rotors, arm = an.vehicle_points(pose, q, GEO)
        x_ee, z_ee = cm.end_effector(tuple(q), arm_p)
        r = am.rotation(*pose[3:])
        expected = pose[:3] + r @ (np.array(GEO.mount) + [x_ee, 0.0, z_ee])
        np.testing.assert_allclose(arm[2], expected, atol=1e-12)
        # a rigid body: the rotors stay on their circle, the links keep their lengths
        np.testing.assert_allclose(np.linalg.norm(rotors - pose[:3], axis=1), 0.25)
        assert np.linalg.norm(arm[1] - arm[0]) == pytest.approx(GEO.l1)
        assert np.linalg.norm(arm[2] - arm[1]) == pytest.approx(GEO.l2)


def _run_dir(tmp_path, quad=True, names=("v",), rows=21):
    """A folder as `cam-cosim run` writes it: resolved scenario and one CSV per variant."""
    from cam_cosim.output.results import write_csv

    folder = tmp_path / "run"
    folder.mkdir()
    text = '[instances.arm]\nfmu = "manipulator"\nparameters = { l1 = 0.3, mount_z = -0.1 }\n'
    if quad:
        text += '[instances.quad]\nfmu = "quadrotor"\nparameters = { l = 0.2 }\n'
    (folder / "scenario.resolved.toml").write_text(text)
    cols = ["time", "arm.q1", "arm.q2"] + ([f"quad.{v}" for v in an._POSE] if quad else [])
    data = np.zeros(rows, dtype=[(c, "f8") for c in cols])
    data["time"] = np.linspace(0.0, 1.0, rows)
    data["arm.q1"] = np.linspace(0.0, 1.0, rows)
    if quad:
        data["quad.z"] = np.linspace(0.0, 2.0, rows)
    for name in names:
        write_csv(folder / f"{name}.csv", data, complete=True)
    return folder


@pytest.mark.parametrize("quad", [True, False], ids=["flight", "fixed base"])
def test_animate_writes_a_gif_with_a_frame_per_interval(tmp_path, quad):
    folder = _run_dir(tmp_path, quad=quad)
    lines = []
    path = an.animate(folder, fps=10, speed=1.0, echo=lines.append)
    assert path == folder / "animation_v.gif"
    with Image.open(path) as im:
        assert im.n_frames == 11   # 0, 0.1, ..., 1.0 s
    assert "11 frames" in lines[0]
    assert not list(folder.glob(".animation-*"))
    mask = os.umask(0o022)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask   # not mkstemp's 0600


def test_a_terminal_sees_a_bar_over_the_frames(tmp_path, monkeypatch, capsys):
    folder = _run_dir(tmp_path, quad=True)
    monkeypatch.setattr(an, "progress_bar", lambda total, *a, **k: Counting(total))
    an.animate(folder, fps=10, speed=1.0, echo=lambda s: None)
    assert Counting.seen == [(11, 11)]


class Counting:
    """A stand-in bar: how far it got out of how many."""

    seen: list = []

    def __init__(self, total):
        self.total, self.n = total, 0

    def update(self, n=1):
        self.n += n

    def close(self):
        Counting.seen.append((self.n, self.total))


def test_the_geometry_is_the_runs_own():
    doc = {"instances": {"arm": {"fmu": "manipulator",
                                 "parameters": {"l1": 0.3, "mount_z": -0.1}},
                         "quad": {"fmu": "quadrotor", "parameters": {"l": 0.2}}}}
    geo = an._geometry(an._instance(doc, "quadrotor", None, "--quad"),
                       an._instance(doc, "manipulator", None, "--arm"))
    assert geo == an.Geometry(rotor_arm=0.2, l1=0.3, l2=cm.DEFAULT_ARM.l2,
                              mount=(0.0, 0.0, -0.1))


def _usage(fn, *args, **kw):
    with pytest.raises(UsageError) as info:
        fn(*args, **kw)
    (p,) = info.value.problems
    return p


def test_bad_input_is_named_and_leaves_nothing(tmp_path):
    folder = _run_dir(tmp_path, names=("a", "b"))
    before = sorted(p.name for p in folder.iterdir())
    assert _usage(an.animate, tmp_path / "nowhere").key == "RESULTS_DIR"
    assert "scenario.resolved.toml" in _usage(an.animate, tmp_path).message
    p = _usage(an.animate, folder)
    assert p.key == "--variant" and "a, b" in p.message
    p = _usage(an.animate, folder, variant="c")
    assert p.key == "--variant" and "no c.csv" in p.message
    assert _usage(an.animate, folder, variant="../a").key == "--variant"
    assert _usage(an.animate, folder, variant="a", out=folder / "x.avi").key == "--out"
    assert _usage(an.animate, folder, variant="a", out=tmp_path / "no" / "x.gif").key == "--out"
    with pytest.raises(UsageError) as info:
        an.animate(folder, variant="a", fps=0, speed=-1)
    assert [q.key for q in info.value.problems] == ["--fps", "--speed"]
    assert _usage(an.animate, folder, variant="a", arm="ghost").key == "--arm"
    assert sorted(p.name for p in folder.iterdir()) == before


def test_signals_not_recorded_are_named(tmp_path):
    folder = _run_dir(tmp_path)
    text = (folder / "v.csv").read_text().replace("quad.psi", "quad.yaw")
    (folder / "v.csv").write_text(text)
    p = _usage(an.animate, folder)
    assert "quad.psi" in p.message and "[record] variables" in p.message


@pytest.mark.skipif(mpl_animation.writers.is_available("ffmpeg"), reason="ffmpeg is here")
def test_mp4_without_ffmpeg_says_so(tmp_path):
    folder = _run_dir(tmp_path)
    p = _usage(an.animate, folder, out=folder / "a.mp4")
    assert "ffmpeg" in p.message
    assert not list(folder.glob("*.mp4")) and not list(folder.glob(".animation-*"))


def test_cli_animate_exit_codes(tmp_path, capsys):
    folder = _run_dir(tmp_path, rows=3)
    assert main(["animate", str(folder), "--fps", "4", "--out", str(tmp_path / "a.gif")]) == 0
    assert (tmp_path / "a.gif").is_file()
    assert main(["animate", str(folder), "--fps", "-1"]) == 2
    assert "--fps" in capsys.readouterr().err
