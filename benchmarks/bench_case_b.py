"""Case B through the master, against a bare FMU loop and against direct model calls.

Usage::

    python benchmarks/bench_case_b.py [--repeat 5] [--scenario tests/data/case_b_1ms/case_b_cable.toml]
                                      [--json PATH]

The default scenario is Case B on the cable arm at a single rate of 1 ms (the direct loop
implements Jacobi with every rate 1); the paper profile's case_b.toml is multi-rate and is
timed by bench_case_c.py.

For each controller variant of the scenario, measured in the same run with
:func:`time.perf_counter`, the three runs interleaved and the best of ``--repeat`` kept
(the machine is shared; interleaving keeps a slow spell from favouring one of them):

* **master**: a reused run of :class:`cam_cosim.engine.execution.Execution` (``fmi2Reset``,
  parameters applied again, initialization, the steps with their NaN checks and the
  recording, ``fmi2Terminate``). *first run* is constructing the execution (loading the
  libraries, ``fmi2Instantiate``) plus its first run; the very first one in the process
  (*cold*) also pays extracting the FMUs and importing their code.
* **bare**: the same FMU call sequence on the same instances in a bare loop -- reset, setup,
  start values, one initialization pass, then per step the same batched ``fmi2GetReal`` of
  the same value references, the same ``fmi2SetReal`` and ``fmi2DoStep`` -- with no NaN
  check, no recording, no events and no watchdog. The master's overhead over this floor,
  *master / bare*, is the figure to keep small (target at most 1.10x). The bare loop must
  reproduce the master's final joint angles exactly (it computes the same thing).
* **direct**: the same system without FMI -- the arm, references, disturbances and
  controllers as the pure functions of :mod:`cam_cosim_fmus.models` in a plain Python loop with
  the same Jacobi coupling (no per-step check, one at the end). Its ``q1``, ``q2`` must agree
  with the master's within 1e-9 rad. *master / direct* is the whole cost of co-simulating
  through pythonfmu FMUs (target 1.25x).

Also the brief's target of one Case B variant (5 s at 1 ms) in under 1 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

from cam_cosim.engine.execution import Execution  # noqa: E402
from cam_cosim_fmus.models import cable_manipulator as arm_model  # noqa: E402
from cam_cosim_fmus.models.disturbance import disturbance_torque  # noqa: E402
from cam_cosim_fmus.models.fntsmc import fntsmc_coefficients, fntsmc_step  # noqa: E402
from cam_cosim_fmus.models.joint_reference import joint_reference  # noqa: E402
from cam_cosim_fmus.models.ladrc import ladrc_coefficients, ladrc_step  # noqa: E402
from cam_cosim_fmus.models.pid import pid_coefficients, pid_step  # noqa: E402
from cam_cosim.scenario.load import load_scenario  # noqa: E402
from cam_cosim.fmi.slave import RealBuffer  # noqa: E402

DEFAULT_SCENARIO = Path(__file__).resolve().parents[1] / "tests" / "data" / "case_b_1ms" / "case_b_cable.toml"

#: Targets.
TARGET_BARE_RATIO = 1.10
TARGET_DIRECT_RATIO = 1.25
TARGET_WALL_S = 1.0

#: Recorded signals compared (and recorded by the direct loop), in this order.
SIGNALS = ("ref1.q_ref", "ref2.q_ref", "arm.q1", "arm.q2", "ctrl1.tau", "ctrl2.tau",
           "dist1.tau", "dist2.tau")

#: The connections the direct loop hard-codes: (from, to), all with gain 1 and offset 0.
COUPLING = {(f"ref{j}.{s}", f"ctrl{j}.{s}") for j in (1, 2)
            for s in ("q_ref", "dq_ref", "ddq_ref")} | {
    (f"arm.q{j}", f"ctrl{j}.q") for j in (1, 2)} | {
    (f"arm.dq{j}", f"ctrl{j}.dq") for j in (1, 2)} | {
    (f"ctrl{j}.tau", f"arm.u{j}") for j in (1, 2)} | {
    (f"dist{j}.tau", f"arm.tau_ext{j}") for j in (1, 2)}

TOLERANCE_RAD = 1e-9


def instance_values(resolved, name: str) -> dict:
    """Parameter values an instance runs with: its start values, then the scenario's."""
    values = {v.name: v.start for v in resolved.index.of(name).values()}
    for sv in resolved.start_values[name]:
        values[sv.variable.name] = (float(sv.value) if sv.variable.type == "Real"
                                    else int(sv.value))
    return values


def controller(fmu: str, p: dict, h: float):
    """``step(state, q_ref, dq_ref, ddq_ref, q, dq) -> (tau, state)`` for a controller FMU.

    ``h`` (s) is the sample time, as the FMU's ``do_step`` gets it.
    """
    if fmu == "fntsmc_leso":
        c = fntsmc_coefficients(p["mbar"], p["wo"], p["beta"], p["gamma"], p["k1"], p["k2"],
                                p["p"], p["tau_max"], p["literal_eq22"], p["sig_tanh"],
                                p["use_dq"], h)

        def step(state, q_ref, dq_ref, ddq_ref, q, dq):
            tau, state, _, _ = fntsmc_step(c, state, q_ref, dq_ref, ddq_ref, q, dq)
            return tau, state
    elif fmu == "ladrc":
        c = ladrc_coefficients(p["b0"], p["wc"], p["wo"], p["tau_max"], h)

        def step(state, q_ref, dq_ref, ddq_ref, q, dq):
            tau, state, _ = ladrc_step(c, state, q_ref, dq_ref, ddq_ref, q)
            return tau, state
    elif fmu == "pid":
        c = pid_coefficients(p["kp"], p["ki"], p["kd"], p["tf"], p["tau_max"], p["kff"],
                             p["use_dq"], h)

        def step(state, q_ref, dq_ref, ddq_ref, q, dq):
            return pid_step(c, state, q_ref, dq_ref, ddq_ref, q, dq)
    else:
        raise ValueError(f"no direct model for controller FMU {fmu!r}")
    return step


def direct_setup(resolved):
    """Everything the direct loop needs that does not depend on the run: parameters."""
    system = resolved.system
    got = {(c.source, c.target) for c in system.connections}
    if got != COUPLING or any(c.gain != 1.0 or c.offset != 0.0 for c in system.connections):
        raise SystemExit("the scenario's connections are not the ones the direct loop "
                         "implements; update COUPLING and direct_run")
    sim = system.simulation
    if sim.algorithm != "jacobi" or any(i.rate != 1 for i in system.instances.values()):
        raise SystemExit("the direct loop implements Jacobi with every rate 1")
    values = {name: instance_values(resolved, name) for name in resolved.names}
    # The arm FMU starts from DEFAULT_ARM itself; its model description declares those start
    # values to 16 significant digits only (a few differ in the last bit), so take the
    # defaults from the model module and the scenario's values on top.
    fields = {f.name for f in dataclasses.fields(arm_model.ArmParameters) if f.init}
    arm_p = dataclasses.replace(arm_model.DEFAULT_ARM, **{
        k: values["arm"][k] for k in system.instances["arm"].parameters if k in fields})
    return sim, values, arm_p


def direct_run(resolved, sim, values, arm_p) -> np.ndarray:
    """Case B with the model functions called directly; rows of :data:`SIGNALS` at ``t_k``."""
    system = resolved.system
    start, h = sim.start, sim.step
    n = resolved.n_steps
    a = values["arm"]
    r1, r2 = ([p[k] for k in ("mode", "q0", "qf", "t_step", "t0", "duration")]
              for p in (values["ref1"], values["ref2"]))
    d1, d2 = ([p[k] for k in ("mode", "amplitude", "omega", "phase", "offset", "sigma", "seed",
                              "clip", "t_on")]
              for p in (values["dist1"], values["dist2"]))
    step1 = controller(system.instances["ctrl1"].fmu, values["ctrl1"], h)
    step2 = controller(system.instances["ctrl2"].fmu, values["ctrl2"], h)

    def ref(p, t):
        return joint_reference(t, *p)

    def dist(p, t, k):
        return disturbance_torque(t, k, *p)

    # Outputs at the start: what each FMU computes when it leaves initialization.
    x = arm_model.equilibrium_state(a["q1_0"], a["q2_0"], arm_p)
    ref1, ref2 = ref(r1, start), ref(r2, start)
    tau_d1, tau_d2 = dist(d1, start, 0), dist(d2, start, 0)
    tau1 = tau2 = 0.0  # the controller FMUs' documented output before their first step
    s1 = s2 = ()
    rows = []
    arm_step = arm_model.step
    for k in range(n):
        t = start + k * h
        rows.append((ref1[0], ref2[0], x[0], x[1], tau1, tau2, tau_d1, tau_d2))
        # Jacobi: every model steps from the others' outputs of t_k.
        new1, s1 = step1(s1, ref1[0], ref1[1], ref1[2], x[0], x[2])
        new2, s2 = step2(s2, ref2[0], ref2[1], ref2[2], x[1], x[3])
        x, _ = arm_step(x, tau1, tau2, tau_d1, tau_d2, h, arm_p)
        tau1, tau2 = new1, new2
        ref1, ref2 = ref(r1, t + h), ref(r2, t + h)
        tau_d1, tau_d2 = dist(d1, t + h, k + 1), dist(d2, t + h, k + 1)
    rows.append((ref1[0], ref2[0], x[0], x[1], tau1, tau2, tau_d1, tau_d2))
    out = np.array(rows)
    if not np.isfinite(out).all():
        raise SystemExit("the direct run produced a non-finite value")
    return out


class BareLoop:
    """The master's FMU call sequence on an execution's instances, and nothing else.

    Per instance it reads the same value references as the master (the connected outputs
    and the recorded ones, in one batched ``fmi2GetReal``) and writes the same inputs (one
    batched ``fmi2SetReal``); it moves values along the links with one ``take``.
    """

    def __init__(self, execution: Execution):
        resolved = execution.resolved
        self.slaves = [execution.slaves[n] for n in resolved.names]
        self.execution = execution
        position = {n: i for i, n in enumerate(resolved.names)}
        wanted: list[list[int]] = [[] for _ in self.slaves]
        for ln in resolved.links:
            wanted[ln.source].append(ln.source_vr)
        for v in resolved.recorded:
            if v.type == "Real" and v.causality == "output":
                wanted[position[v.instance]].append(v.value_reference)
        reads, flat = [], []
        for i, vrs in enumerate(wanted):
            vrs = list(dict.fromkeys(vrs))
            if vrs:
                reads.append((i, vrs))
                flat += [(i, vr) for vr in vrs]
        pos = {key: j for j, key in enumerate(flat)}
        self.outputs = np.zeros(len(flat))
        self.reads = []
        o = 0
        for i, vrs in reads:
            self.reads.append((self.slaves[i], RealBuffer(vrs, self.outputs[o:o + len(vrs)])))
            o += len(vrs)
        links = sorted(resolved.links, key=lambda ln: ln.target)
        self.inputs = np.zeros(len(links))
        self.src = np.array([pos[(ln.source, ln.source_vr)] for ln in links], dtype=np.intp)
        self.sets = []
        a = 0
        while a < len(links):
            b = a
            while b < len(links) and links[b].target == links[a].target:
                b += 1
            self.sets.append((self.slaves[links[a].target],
                              RealBuffer([ln.target_vr for ln in links[a:b]],
                                         self.inputs[a:b])))
            a = b
        self.resolved = resolved

    def run(self) -> np.ndarray:
        """One run from reset to terminate; returns the outputs at the end."""
        sim = self.resolved.system.simulation
        start, h, n = sim.start, sim.step, self.resolved.n_steps
        slaves, reads, sets = self.slaves, self.reads, self.sets
        outputs, inputs, src = self.outputs, self.inputs, self.src
        for s in slaves:
            s.reset()
            s.setup_experiment(start, start + n * h)
        for name, s in zip(self.resolved.names, slaves):
            for sv in self.resolved.start_values[name]:
                v = sv.variable
                if v.type == "Real":
                    s.set_real_values([v.value_reference], [float(sv.value)])
                else:
                    s.set_integer([v.value_reference], [int(sv.value)])
        for s in slaves:
            s.enter_initialization_mode()
        for _ in range(3):   # the master settles initial values in about this many passes
            for s, buf in reads:
                s.get_real(buf)
            outputs.take(src, out=inputs, mode="clip")
            for s, buf in sets:
                s.set_real(buf)
        for s in slaves:
            s.exit_initialization_mode()
        for s, buf in reads:
            s.get_real(buf)
        for k in range(n):
            t = start + k * h
            for s, buf in reads:
                s.get_real(buf)
            outputs.take(src, out=inputs, mode="clip")
            for s, buf in sets:
                s.set_real(buf)
            for s in slaves:
                s.do_step(t, h)
        for s, buf in reads:
            s.get_real(buf)
        for s in slaves:
            s.terminate()
        return outputs.copy()

    def angle(self, name: str) -> float:
        """The last value read of output ``instance.variable``."""
        var = self.resolved.index.variable(name)
        i = self.resolved.names.index(var.instance)
        o = 0
        for s, buf in self.reads:
            if s is self.slaves[i]:
                j = list(buf.vrs).index(var.value_reference)
                return float(self.outputs[o + j])
            o += len(buf)
        raise KeyError(name)


class NullSlave:
    """A slave that does nothing, with the variables of a real instance: what the master
    and the bare loop cost by themselves, without the FMUs' time (which dominates, and
    whose jitter on a shared machine is as large as the master's own cost)."""

    def __init__(self, name: str, variables):
        self.name = name
        self.variables = tuple(variables)
        self.state = "loaded"

    def instantiate(self):
        self.state = "instantiated"

    def reset(self):
        self.state = "instantiated"

    def setup_experiment(self, start, stop=None, tolerance=None):
        pass

    def enter_initialization_mode(self):
        self.state = "initialization"

    def exit_initialization_mode(self):
        self.state = "step"

    def terminate(self):
        self.state = "terminated"

    def close(self):
        self.state = "closed"

    def get_real(self, buffer):
        return buffer.values

    def set_real(self, buffer):
        pass

    def set_real_values(self, vrs, values):
        pass

    def set_integer(self, vrs, values):
        pass

    def set_boolean(self, vrs, values):
        pass

    def set_string(self, vrs, values):
        pass

    def get_integer(self, vrs):
        return [0] * len(vrs)

    def get_boolean(self, vrs):
        return [False] * len(vrs)

    def do_step(self, t, h):
        pass


def own_costs(resolved, repeat: int) -> tuple[float, float]:
    """``(master, bare)`` seconds of a run on null slaves (best of ``repeat``, interleaved)."""
    index = resolved.index
    factory = lambda inst: NullSlave(inst.name, index.of(inst.name).values())  # noqa: E731
    master_t, bare_t = [], []
    with Execution(resolved, slave_factory=factory) as execution:
        bare = BareLoop(execution)
        for _ in range(repeat):
            t0 = time.perf_counter()
            execution.run(raise_errors=True)
            master_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            bare.run()
            bare_t.append(time.perf_counter() - t0)
    return min(master_t), min(bare_t)


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9, help="best of N (default 9)")
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    add_json_argument(parser)
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    figures = Figures("bench_case_b")

    scenario = load_scenario(args.scenario)   # builds the FMUs outside the timings
    first = next(iter(scenario.variants.values()))
    sim, n = first.system.simulation, first.n_steps
    print(f"{args.scenario.name}: {sim.stop - sim.start:g} s at {sim.step:g} s = {n} steps, "
          f"{len(first.names)} instances, {sim.algorithm}; best of {args.repeat}, interleaved")
    header = (f"{'variant':<20} {'cold 1st':>9} {'1st run':>9} {'master':>8} {'us/step':>8} "
              f"{'bare':>8} {'direct':>8} {'m/bare':>7} {'m/direct':>8} {'q diff':>8}")
    print(header)
    print("-" * len(header))
    figures["steps"] = n
    rows, own = [], []
    for name, resolved in scenario.variants.items():
        label = scenario.labels[name]
        t0 = time.perf_counter()
        execution = Execution(resolved)
        result = execution.run(raise_errors=True)
        cold = time.perf_counter() - t0
        execution.close()
        first_times = []
        for _ in range(min(args.repeat, 3)):
            t0 = time.perf_counter()
            ex = Execution(resolved)
            ex.run(raise_errors=True)
            first_times.append(time.perf_counter() - t0)
            ex.close()
        setup = direct_setup(resolved)
        master_t, bare_t, direct_t = [], [], []
        with Execution(resolved) as execution:
            bare = BareLoop(execution)
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                result = execution.run(raise_errors=True)
                master_t.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                bare.run()
                bare_t.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                direct = direct_run(resolved, *setup)
                direct_t.append(time.perf_counter() - t0)
            bare_q = (bare.angle("arm.q1"), bare.angle("arm.q2"))
        master_rows = np.column_stack([result.data[s] for s in SIGNALS])
        dq = float(np.max(np.abs(master_rows[:, 2:4] - direct[:, 2:4])))
        if not dq < TOLERANCE_RAD:  # also refuses NaN
            raise SystemExit(f"{label}: the direct run's q1, q2 differ from the master's by "
                             f"{dq:.3g} rad: not the same system")
        master_q = (float(result.data["arm.q1"][-1]), float(result.data["arm.q2"][-1]))
        if bare_q != master_q:
            raise SystemExit(f"{label}: the bare loop ends at q = {bare_q}, the master at "
                             f"{master_q}: not the same call sequence")
        m, b, d = min(master_t), min(bare_t), min(direct_t)
        null_m, null_b = own_costs(resolved, args.repeat)
        own_us = (null_m - null_b) / n * 1e6
        figures[f"{name}.master_own_us_per_step"] = own_us
        figures[f"{name}.master_over_bare_from_own_cost"] = 1.0 + (null_m - null_b) / b
        own.append((label, own_us, 1.0 + (null_m - null_b) / b, null_m / n * 1e6,
                    null_b / n * 1e6, b / n * 1e6))
        # Each master run is paired with the bare run right after it: the median of the
        # pairs' ratios is robust to a slow spell of the machine, as the bests are.
        paired = float(np.median(np.array(master_t) / np.array(bare_t)))
        rows.append((name, label, cold, min(first_times), m, b, d))
        print(f"{label:<20} {cold:>8.3f}s {min(first_times):>8.3f}s {m:>7.3f}s "
              f"{m / n * 1e6:>8.1f} {b:>7.3f}s {d:>7.3f}s {m / b:>6.3f}x {m / d:>7.2f}x "
              f"{dq:>8.2g}   (paired median m/bare {paired:.3f}x)")
        figures[f"{name}.master_over_bare_paired_median"] = paired
        for key, value in (("cold_first_run_s", cold), ("first_run_s", min(first_times)),
                           ("master_s", m), ("master_us_per_step", m / n * 1e6),
                           ("bare_s", b), ("direct_s", d), ("master_over_bare", m / b),
                           ("master_over_direct", m / d), ("q_diff_rad", dq)):
            figures[f"{name}.{key}"] = value
    print("master: a reused run; bare: the same FMU calls with nothing else; direct: the "
          "model functions without FMI. q diff: max |master - direct| of q1, q2 (rad).\n"
          "Ratios are of the best times; the paired median is the median over the "
          "interleaved (master, bare) pairs.")
    print()
    worst_bare = max(r[4] / r[5] for r in rows)
    worst_direct = max(r[4] / r[6] for r in rows)
    print("The master's own cost, on slaves that do nothing (no FMU time, so no FMU "
          "jitter): master and bare loop in us/step, the master's overhead, and the ratio it "
          "gives over the bare FMU loop (1 + overhead / bare FMU step):")
    for label, own_us, ratio, nm, nb, fb in own:
        print(f"  {label:<20} master {nm:6.2f}  bare {nb:6.2f}  overhead {own_us:5.2f} "
              f"us/step of {fb:6.1f} -> {ratio:.3f}x")
    print()
    print(f"Target: the master within {TARGET_BARE_RATIO}x of the bare FMU loop (measured "
          "ratio of the bests; and from the master's own cost)")
    for (name, label, _, _, m, b, _), (_, _, ratio, _, _, _) in zip(rows, own):
        print(f"  {verdict(m / b <= TARGET_BARE_RATIO)}  {label:<20} {m / b:.3f}x   "
              f"{verdict(ratio <= TARGET_BARE_RATIO)} {ratio:.3f}x from the own cost")
    print(f"Target: FMU co-simulation within {TARGET_DIRECT_RATIO}x of direct calls")
    for name, label, _, _, m, _, d in rows:
        print(f"  {verdict(m / d <= TARGET_DIRECT_RATIO)}  {label:<20} {m / d:.2f}x")
    print(f"Target: one Case B variant ({sim.stop - sim.start:g} s at {sim.step:g} s) in "
          f"under {TARGET_WALL_S:g} s")
    for name, label, cold, first_run, m, _, _ in rows:
        print(f"  {verdict(cold < TARGET_WALL_S)}  {label:<20} cold first run incl. "
              f"instantiate {cold:.3f} s")
        print(f"  {verdict(first_run < TARGET_WALL_S)}  {label:<20} first run incl. "
              f"instantiate {first_run:.3f} s")
        print(f"  {verdict(m < TARGET_WALL_S)}  {label:<20} reused run {m:.3f} s")
    figures["worst_master_over_bare"] = worst_bare
    figures["worst_master_over_direct"] = worst_direct
    figures["target_master_over_bare"] = TARGET_BARE_RATIO
    figures["target_master_over_direct"] = TARGET_DIRECT_RATIO
    figures["bare_target_met"] = worst_bare <= TARGET_BARE_RATIO
    figures["worst_master_over_bare_from_own_cost"] = max(r[2] for r in own)
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
