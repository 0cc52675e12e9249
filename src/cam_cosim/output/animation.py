"""Animation of a run: the quadrotor flying and its arm moving, as GIF or MP4.

``cam-cosim animate RESULTS_DIR`` reads what ``cam-cosim run`` wrote -- the recorded CSV of
a variant and ``scenario.resolved.toml`` -- and draws, frame by frame, the quadrotor's X
frame at its recorded position and attitude and the two links of the arm at the recorded
joint angles, with the path flown so far. The geometry comes from the run's own
parameters (rotor arm ``l`` of the quadrotor; ``l1, l2`` and the mount point of the arm),
the models' defaults where the run kept them. A run without a quadrotor (Cases A and B)
shows the arm on a fixed base.

Frames (inertial, z up): the body's axes are those of :mod:`cam_cosim_fmus.models.quadrotor` (x
forward, y left, z up); rotor 1 rear left, 2 rear right, 3 front right, 4 front left, at ``l``
from the centre on the diagonals. The links move in the body x-z plane, joint 1 at the mount
point, ``q = 0`` hanging down (:func:`cam_cosim_fmus.models.cable_manipulator.end_effector`).

Only data is read: the scenario file is parsed as TOML, never executed.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cam_cosim_fmus.models.aerial_manipulator import rotation
from cam_cosim_fmus.models.cable_manipulator import DEFAULT_ARM
from cam_cosim_fmus.models.quadrotor import DEFAULT_QUADROTOR

from .. import interrupts
from ..errors import Interrupted, Problem, UsageError
from ..safe_io import (atomic_path, folder_file, read_capped, writable_folder,
                       write_failure)
from ..scenario.fields import parse_toml_text
from ..scenario.system import file_name_problem
from .progress import progress_bar
from .report import RESOLVED_FILE
from .results import read_csv

__all__ = ["Geometry", "vehicle_points", "animate", "FORMATS"]

#: Output formats by file suffix.
FORMATS = (".gif", ".mp4")

_POSE = ("x", "y", "z", "phi", "theta", "psi")
_JOINTS = ("q1", "q2")


@dataclass(frozen=True)
class Geometry:
    """What the drawing needs of the vehicle (m).

    Attributes
    ----------
    rotor_arm : float
        Distance from the centre of mass to each rotor.
    l1, l2 : float
        Link lengths.
    mount : (float, float, float)
        Joint 1 in body coordinates from the centre of mass.
    """

    rotor_arm: float = DEFAULT_QUADROTOR.l
    l1: float = DEFAULT_ARM.l1
    l2: float = DEFAULT_ARM.l2
    mount: tuple[float, float, float] = (0.0, 0.0, -0.05)


def vehicle_points(pose: Sequence[float], q: Sequence[float], geometry: Geometry):
    """The drawn points of the vehicle in inertial coordinates (m).

    Parameters
    ----------
    pose : sequence of 6 float
        ``(x, y, z, phi, theta, psi)``: position (m) and ZYX Euler angles (rad).
    q : sequence of 2 float
        Joint angles (rad).
    geometry : Geometry

    Returns
    -------
    rotors : numpy.ndarray, shape (4, 3)
        Rotors 1-4.
    arm : numpy.ndarray, shape (3, 3)
        Joint 1 (the mount), joint 2 and the end effector.
    """
    centre = np.asarray(pose[:3], dtype=float)
    r = rotation(*pose[3:6])
    a = geometry.rotor_arm / math.sqrt(2.0)
    body_rotors = np.array([[-a, a, 0.0], [-a, -a, 0.0], [a, -a, 0.0], [a, a, 0.0]])
    q1, q12 = q[0], q[0] + q[1]
    mount = np.asarray(geometry.mount, dtype=float)
    elbow = mount + geometry.l1 * np.array([-math.sin(q1), 0.0, -math.cos(q1)])
    tip = elbow + geometry.l2 * np.array([-math.sin(q12), 0.0, -math.cos(q12)])
    body_arm = np.array([mount, elbow, tip])
    return centre + body_rotors @ r.T, centre + body_arm @ r.T


def _read_resolved(results_dir: Path) -> dict:
    path = results_dir / RESOLVED_FILE
    if not os.path.lexists(path):
        raise UsageError.single("RESULTS_DIR", f"{results_dir} holds no {RESOLVED_FILE}: name a "
                                               "folder written by `cam-cosim run`")
    checked, problem = folder_file(results_dir, RESOLVED_FILE, "resolved scenario")
    if problem is not None:
        raise UsageError.single("RESULTS_DIR", problem)
    try:
        doc, problems = parse_toml_text(read_capped(checked, "resolved scenario")
                                        .decode("utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError.single("RESULTS_DIR", f"cannot read {path}: {exc}") from None
    if problems:
        raise UsageError([Problem(str(path), key, message) for key, message in problems])
    return doc


def _instance(doc: dict, fmu: str, chosen: str | None, option: str) -> tuple[str, dict] | None:
    """The instance (name, table) of a built-in FMU, or the one named by ``option``."""
    instances = doc.get("instances", {})
    if not isinstance(instances, dict):
        return None
    if chosen is not None:
        if chosen not in instances or not isinstance(instances[chosen], dict):
            raise UsageError.single(option, f"no instance {chosen!r} in the run; instances: "
                                            f"{', '.join(instances)}")
        return chosen, instances[chosen]
    found = [(n, t) for n, t in instances.items() if isinstance(t, dict)
             and t.get("fmu") == fmu]
    if len(found) > 1:
        raise UsageError.single(option, f"the run has several {fmu} instances "
                                        f"({', '.join(n for n, _ in found)}): name one")
    return found[0] if found else None


def _number(table: dict, name: str, default: float) -> float:
    value = table.get("parameters", {}).get(name, default)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
        else default


def _geometry(quad: tuple[str, dict] | None, arm: tuple[str, dict]) -> Geometry:
    g = Geometry()
    arm_t = arm[1]
    return Geometry(
        rotor_arm=_number(quad[1], "l", g.rotor_arm) if quad else g.rotor_arm,
        l1=_number(arm_t, "l1", g.l1), l2=_number(arm_t, "l2", g.l2),
        mount=tuple(_number(arm_t, f"mount_{a}", m) for a, m in zip("xyz", g.mount)))


def _variant_csv(results_dir: Path, variant: str | None) -> tuple[str, Path]:
    csvs = sorted(p for p in results_dir.glob("*.csv") if p.is_file())
    if variant is not None:
        problem = file_name_problem(variant)
        if problem is not None:
            raise UsageError.single("--variant", f"{variant!r}: {problem}")
        path = results_dir / f"{variant}.csv"
        if not path.is_file():
            raise UsageError.single("--variant", f"no {variant}.csv in {results_dir}; the run "
                                                 f"has {', '.join(p.stem for p in csvs) or 'none'}")
        return variant, path
    if not csvs:
        raise UsageError.single("RESULTS_DIR", f"{results_dir} holds no results CSV")
    if len(csvs) > 1:
        raise UsageError.single("--variant", f"the run has {len(csvs)} variants "
                                             f"({', '.join(p.stem for p in csvs)}): name one")
    return csvs[0].stem, csvs[0]


def _out_path(results_dir: Path, out: str | os.PathLike | None, variant: str) -> Path:
    path = Path(out) if out is not None else results_dir / f"animation_{variant}.gif"
    if path.suffix.lower() not in FORMATS:
        raise UsageError.single("--out", f"{path}: expected a file ending in "
                                         f"{' or '.join(FORMATS)}")
    if not path.parent.is_dir():
        raise UsageError.single("--out", f"{path.parent} is not an existing folder")
    if path.is_dir():
        raise UsageError.single("--out", f"{path} is a folder; name a file")
    return path


def animate(results_dir: str | os.PathLike, out: str | os.PathLike | None = None, *,
            variant: str | None = None, fps: float = 20.0, speed: float = 1.0,
            quad: str | None = None, arm: str | None = None,
            echo: Callable[[str], None] = print, progress: bool = True,
            warn: Callable[[str], None] = lambda text: print(text, file=sys.stderr)) -> Path:
    """Write the animation of one variant of a run.

    Parameters
    ----------
    results_dir : path
        A folder written by ``cam-cosim run``.
    out : path, optional
        ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg). Default
        ``RESULTS_DIR/animation_<variant>.gif``.
    variant : str, optional
        Which variant's CSV; needed when the run has several.
    fps : float
        Frames per second of the video.
    speed : float
        Simulated seconds per video second (2 = twice as fast as real time).
    quad, arm : str, optional
        The instances to draw, when the run has several quadrotors or manipulators.
    echo : callable
        Where the summary line goes.
    warn : callable
        Where a warning goes (default standard error): a CSV whose last line is cut short.
    progress : bool
        A bar over the frames on a terminal (:mod:`cam_cosim.output.progress`; none elsewhere).

    Returns
    -------
    Path
        The file written. Nothing is left behind when it fails.

    Raises
    ------
    UsageError
        For a folder that is not a run's, an unknown variant, signals that were not recorded,
        a bad frame rate, speed or output file, or MP4 without ffmpeg.
    """
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise UsageError.single("RESULTS_DIR", f"{results_dir} is not a folder")
    problems = []
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= 120):
        problems.append(Problem("command line", "--fps", f"expected 0 < fps <= 120, got {fps!r}"))
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        problems.append(Problem("command line", "--speed", f"expected a positive number, "
                                                           f"got {speed!r}"))
    if problems:
        raise UsageError(problems)
    doc = _read_resolved(results_dir)
    name, csv_path = _variant_csv(results_dir, variant)
    path = _out_path(results_dir, out, name)
    quad_inst = _instance(doc, "quadrotor", quad, "--quad")
    arm_inst = _instance(doc, "manipulator", arm, "--arm")
    if arm_inst is None:
        raise UsageError.single("--arm", "the run has no manipulator instance to draw")
    checked, problem = folder_file(results_dir, csv_path.name, "results CSV")
    if problem is not None:
        raise UsageError.single("RESULTS_DIR", f"cannot read {csv_path.name}: {problem}")
    cut: list[int] = []
    try:
        data, _, _ = read_csv(checked, on_cut=cut.append)
    except (OSError, ValueError) as exc:
        raise UsageError.single("RESULTS_DIR", f"cannot read {csv_path.name}: "
                                               f"{getattr(exc, 'strerror', None) or exc}") \
            from None
    if cut:
        warn(f"warning: {csv_path.name} ends in a line cut short ({cut[0]} bytes, left "
             f"out): the file was cut after it was written; animating its {len(data)} "
             "whole rows")
    columns = set(data.dtype.names or ())
    wanted = [f"{arm_inst[0]}.{j}" for j in _JOINTS]
    if quad_inst is not None:
        wanted += [f"{quad_inst[0]}.{v}" for v in _POSE]
    missing = [w for w in wanted if w not in columns]
    if missing:
        raise UsageError.single("RESULTS_DIR", f"{csv_path.name} lacks {', '.join(missing)}: "
                                               "add them to [record] variables and run again")
    if len(data) < 2:
        raise UsageError.single("RESULTS_DIR", f"{csv_path.name} has fewer than two rows")
    geometry = _geometry(quad_inst, arm_inst)
    t = data["time"]
    pose = (np.column_stack([data[f"{quad_inst[0]}.{v}"] for v in _POSE]) if quad_inst
            else np.zeros((len(t), 6)))
    q = np.column_stack([data[w] for w in wanted[:2]])
    frames = np.searchsorted(t, np.arange(t[0], t[-1] + 1e-12, speed / fps))
    frames = np.minimum(frames, len(t) - 1)
    _write(path, t, pose, q, frames, geometry, fps, label=name, progress=progress)
    echo(f"{len(frames)} frames ({t[-1] - t[0]:.3g} s at {speed:g}x, {fps:g} fps) in {path}")
    return path


def _write(path: Path, t, pose, q, frames, geometry: Geometry, fps: float, label: str,
           progress: bool = True):
    if path.suffix.lower() == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise UsageError.single("--out", "writing MP4 needs ffmpeg on the PATH; write a "
                                             ".gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        writer = animation.PillowWriter(fps=fps)
    fig = Figure(figsize=(5.0, 5.0), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    # Half the box around the vehicle: room for the arm stretched out in any direction.
    reach = 1.2 * (max(geometry.rotor_arm, math.dist((0, 0, 0), geometry.mount)
                       + geometry.l1 + geometry.l2))
    (frame_a,) = ax.plot([], [], [], color="0.2", lw=2.5)
    (frame_b,) = ax.plot([], [], [], color="0.2", lw=2.5)
    (rotors,) = ax.plot([], [], [], "o", color="tab:blue", ms=7)
    (links,) = ax.plot([], [], [], "-o", color="tab:orange", lw=3, ms=4)
    (trail,) = ax.plot([], [], [], color="tab:green", lw=1, alpha=0.7)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")

    def draw(i):
        k = frames[i]
        rot, arm_pts = vehicle_points(pose[k], q[k], geometry)
        for line, (a, b) in ((frame_a, (0, 2)), (frame_b, (1, 3))):
            line.set_data_3d(*np.array([rot[a], rot[b]]).T)
        rotors.set_data_3d(*rot.T)
        links.set_data_3d(*np.vstack([pose[k][:3], arm_pts]).T)
        trail.set_data_3d(*pose[: k + 1, :3].T)
        c = pose[k][:3]
        ax.set_xlim(c[0] - reach, c[0] + reach)
        ax.set_ylim(c[1] - reach, c[1] + reach)
        ax.set_zlim(c[2] - reach, c[2] + reach)
        ax.set_title(f"{label}   t = {t[k]:6.2f} s")
        return frame_a, frame_b, rotors, links, trail

    problem = writable_folder(path.parent)
    if problem is not None:
        raise UsageError.single("--out", f"cannot write {path}: {problem}")
    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    bar = progress_bar(len(frames), f"animate {label}", "frame", enabled=progress,
                       lines=False)
    last = [0]

    def advance(current: int, total: int) -> None:
        bar.update(current + 1 - last[0])
        last[0] = current + 1

    # Written to a new temporary file beside the target and renamed: a failure (or an
    # interrupt) leaves no partial file, and a link planted at the target is not followed.
    try:
        with atomic_path(path) as tmp:
            try:
                anim.save(tmp, writer=writer, progress_callback=advance)
            except OSError as exc:
                raise write_failure(path, exc) from None
            except Exception:
                # A Ctrl-C before the first frame makes the writer's own clean-up fail
                # (Pillow has no frame to save): that error is the interrupt.
                signum = interrupts.received()
                if signum is not None:
                    raise Interrupted(signum) from None
                raise
    finally:
        bar.close()
