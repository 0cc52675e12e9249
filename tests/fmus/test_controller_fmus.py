"""Build-then-simulate tests of the controller and source FMUs (pid, ladrc, fntsmc_leso,
joint_reference, disturbance): model-description validity, agreement with the pure
functions, FMU-state save/restore, several instances in one process, reset."""

import math

import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from cam_cosim_fmus.models.disturbance import disturbance_torque  # noqa: E402
from cam_cosim_fmus.models.fntsmc import fntsmc_coefficients, fntsmc_step  # noqa: E402
from cam_cosim_fmus.models.joint_reference import joint_reference  # noqa: E402
from cam_cosim_fmus.models.ladrc import ladrc_coefficients, ladrc_step  # noqa: E402
from cam_cosim_fmus.models.pid import pid_coefficients, pid_step  # noqa: E402

pytestmark = pytest.mark.integration

NAMES = ("pid", "ladrc", "fntsmc_leso", "joint_reference", "disturbance")
H = 1e-3


@pytest.fixture(scope="module")
def unzipped(builtin_fmu, tmp_path_factory):
    """Built-in name -> (model description, unzip directory), extracted once."""
    out = {}
    for name in NAMES:
        path = builtin_fmu(name)
        md = fmpy.read_model_description(str(path))
        out[name] = (path, md, fmpy.extract(str(path), tmp_path_factory.mktemp(name)))
    return out


class Instance:
    """One FMU instance driven directly through fmpy's FMU2Slave."""

    def __init__(self, unzipped, name, instance_name=None):
        _, md, unzipdir = unzipped[name]
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=instance_name or name)
        self.fmu.instantiate()
        self.failed = False

    def initialize(self, start=0.0, **params):
        self.fmu.setupExperiment(startTime=start)
        self.set(**params)
        self.fmu.enterInitializationMode()
        try:
            self.fmu.exitInitializationMode()
        except FMICallException:
            self.failed = True
            raise

    def set(self, **values):
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            else:
                self.fmu.setReal([v.valueReference], [float(value)])

    def get(self, *names):
        out = []
        for name in names:
            v = self.vars[name]
            if v.type == "Integer":
                out.append(self.fmu.getInteger([v.valueReference])[0])
            else:
                out.append(self.fmu.getReal([v.valueReference])[0])
        return out

    def start(self, name):
        v = self.vars[name]
        return int(v.start) if v.type == "Integer" else float(v.start)

    def free(self):
        # pythonfmu reports any exception in initialization as fmi2Fatal, after which FMI
        # allows no further call; terminating or freeing such an instance (and so unloading
        # the library) was seen to crash the process later. It is deliberately leaked.
        if self.failed:
            return
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture
def make(unzipped):
    created = []

    def factory(name, instance_name=None):
        inst = Instance(unzipped, name, instance_name)
        created.append(inst)
        return inst

    yield factory
    for inst in created:
        inst.free()


def _inputs(k, h=H):
    """Prescribed controller inputs at sample k: a cycloid-like reference, a lagging q."""
    t = k * h
    return (0.8 * (1.0 - math.cos(2.0 * t)), 1.6 * math.sin(2.0 * t), 3.2 * math.cos(2.0 * t),
            0.7 * (1.0 - math.cos(2.0 * t - 0.2)) + 0.01 * math.sin(40.0 * t),
            1.4 * math.sin(2.0 * t - 0.2) + 0.4 * math.cos(40.0 * t))


INPUT_NAMES = ("q_ref", "dq_ref", "ddq_ref", "q", "dq")

# Non-default parameters for each controller.
PARAMS = {
    "pid": dict(kp=12.0, ki=3.0, kd=0.5, tf=0.004, tau_max=2.0, kff=0.02, use_dq=0),
    "ladrc": dict(b0=30.0, wc=15.0, wo=120.0, tau_max=2.5),
    "fntsmc_leso": dict(mbar=0.04, wo=300.0, beta=0.05, gamma=1.6, k1=8.0, k2=30.0, p=0.6,
                        tau_max=3.0, literal_eq22=0, sig_tanh=0, use_dq=1),
}


def _pid(c, state, x):
    tau, state = pid_step(c, state, *x)
    return tau, state, ()


def _ladrc(c, state, x):
    return ladrc_step(c, state, *x[:4])      # the LADRC does not use dq


def _fntsmc(c, state, x):
    tau, state, z, s = fntsmc_step(c, state, *x)
    return tau, state, z + (s,)


def _pure(name, p, h):
    """(coefficients, step) of the pure-function twin; step returns (tau, state, extras)."""
    if name == "pid":
        return pid_coefficients(p["kp"], p["ki"], p["kd"], p["tf"], p["tau_max"], p["kff"],
                                p["use_dq"], h), _pid
    if name == "ladrc":
        return ladrc_coefficients(p["b0"], p["wc"], p["wo"], p["tau_max"], h), _ladrc
    return fntsmc_coefficients(p["mbar"], p["wo"], p["beta"], p["gamma"], p["k1"], p["k2"],
                               p["p"], p["tau_max"], p["literal_eq22"], p["sig_tanh"],
                               p["use_dq"], h), _fntsmc


EXTRA_OUTPUTS = {"pid": (), "ladrc": ("q_hat", "dq_hat", "f_hat"),
                 "fntsmc_leso": ("q_hat", "dq_hat", "f_hat", "s")}


@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_valid(unzipped, name):
    path, md, _ = unzipped[name]
    assert validate_fmu(str(path)) == []
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit, v.name


@pytest.mark.parametrize("name", ["pid", "ladrc", "fntsmc_leso"])
def test_controller_fmu_matches_pure_function(make, name):
    inst = make(name)
    params = dict(PARAMS[name])
    inst.initialize(**params)
    assert inst.get("tau") == [0.0]
    c, step = _pure(name, params, H)
    state = ()
    worst = 0.0
    for k in range(600):
        if k == 300:                 # tunable gain changed on line: both recompute
            key = {"pid": "kp", "ladrc": "wc", "fntsmc_leso": "k1"}[name]
            params[key] *= 1.5
            inst.set(**{key: params[key]})
            c, step = _pure(name, params, H)
        # From sample 450 on the master uses a 2 ms step: both rediscretise.
        h = H if k < 450 else 2 * H
        if k == 450:
            c, step = _pure(name, params, h)
        j = k if k < 450 else 450 + 2 * (k - 450)       # time index in units of H
        x = _inputs(j)
        inst.set(**dict(zip(INPUT_NAMES, x)))
        inst.fmu.doStep(j * H, h)
        tau, state, extra = step(c, state, x)
        got = inst.get("tau", *EXTRA_OUTPUTS[name])
        for g, w in zip(got, (tau,) + tuple(extra)):
            worst = max(worst, abs(g - w))
    assert worst <= 1e-12


def test_joint_reference_fmu_samples_the_communication_point(make):
    inst = make("joint_reference")
    start, n = 0.5, 300
    for i, (mode, p) in enumerate(((1, dict(q0=0.1, qf=1.2, t0=0.6, duration=0.1)),
                                   (0, dict(q0=0.1, qf=1.2, t_step=0.6)))):
        if i:
            inst.fmu.reset()
        inst.initialize(start=start, mode=mode, **p)
        full = dict(mode=mode, q0=0.1, qf=1.2, t_step=0.0, t0=0.0, duration=1.0)
        full.update(p)

        def ref(t):
            return joint_reference(t, full["mode"], full["q0"], full["qf"], full["t_step"],
                                   full["t0"], full["duration"])

        assert inst.get("q_ref", "dq_ref", "ddq_ref") == list(ref(start))
        for k in range(n):
            inst.fmu.doStep(start + k * H, H)
            expected = ref(start + k * H + H)
            assert inst.get("q_ref", "dq_ref", "ddq_ref") == pytest.approx(
                list(expected), abs=1e-12)
        assert inst.get("q_ref")[0] == 1.2


def test_disturbance_fmu_matches_pure_function_and_holds_per_step(make):
    inst = make("disturbance")
    start = 0.25
    for mode in (1, 2):
        if mode == 2:
            inst.fmu.reset()
        p = dict(mode=mode, amplitude=2.0, omega=math.pi, phase=0.3, offset=0.1, sigma=1.0,
                 seed=1234, clip=0.0, t_on=0.3)
        inst.initialize(start=start, **p)
        args = dict(p)
        for k in range(200):
            t = start + k * H
            assert inst.get("tau")[0] == pytest.approx(disturbance_torque(t, k, **args),
                                                       abs=1e-12)
            inst.fmu.doStep(t, H)


@pytest.mark.parametrize("name", ["pid", "ladrc", "fntsmc_leso", "disturbance"])
def test_fmu_state_round_trip_continues_bit_identically(make, name):
    inst = make(name)
    params = dict(PARAMS.get(name, dict(mode=2, seed=99)))
    inst.initialize(**params)
    outputs = [v.name for v in inst.md.modelVariables if v.causality == "output"]

    def run(k0, n):
        rows = []
        for k in range(k0, k0 + n):
            if name != "disturbance":
                inst.set(**dict(zip(INPUT_NAMES, _inputs(k))))
            inst.fmu.doStep(k * H, H)
            rows.append(inst.get(*outputs))
        return rows

    run(0, 150)
    saved = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(saved)
    first = run(150, 150)
    # Change a parameter after saving: restoring must bring it (and the caches) back.
    if name != "disturbance":
        key = next(iter(params))
        inst.set(**{key: 2.0 * params[key]})
    else:
        inst.set(seed=5)
    inst.fmu.setFMUstate(saved)
    second = run(150, 150)
    inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(blob))
    third = run(150, 150)
    inst.fmu.freeFMUstate(saved)
    assert first == second == third       # exact equality, not a tolerance


def test_several_instances_of_several_fmus_in_one_process(make):
    # One reference drives four controllers (two PIDs with different gains), each closing
    # the loop on its own double-integrator joint, with one disturbance on every joint.
    ref = make("joint_reference", "ref")
    dist = make("disturbance", "dist")
    pid_a, pid_b = make("pid", "pid_a"), make("pid", "pid_b")
    ladrc, fnt = make("ladrc", "ladrc"), make("fntsmc_leso", "fnt")
    ref.initialize(mode=1, q0=0.0, qf=1.0, t0=0.0, duration=1.0)
    dist.initialize(mode=1, amplitude=0.3, omega=math.pi)
    gains_a = dict(kp=10.0, ki=5.0, kd=0.6, tf=0.005, tau_max=5.0, kff=0.0, use_dq=0)
    gains_b = dict(kp=3.0, ki=0.0, kd=0.2, tf=0.0, tau_max=5.0, kff=0.03, use_dq=1)
    pid_a.initialize(**gains_a)
    pid_b.initialize(**gains_b)
    ladrc.initialize()
    fnt.initialize(k2=40.0)
    controllers = {"pid_a": pid_a, "pid_b": pid_b, "ladrc": ladrc, "fnt": fnt}
    pure = {"pid_a": _pure("pid", gains_a, H), "pid_b": _pure("pid", gains_b, H),
            "ladrc": _pure("ladrc", dict(b0=1.0 / 0.03, wc=20.0, wo=100.0, tau_max=5.0), H),
            "fnt": _pure("fntsmc_leso", dict(mbar=0.03, wo=500.25, beta=0.045, gamma=1.5,
                                             k1=9.55, k2=40.0, p=0.5, tau_max=5.0,
                                             literal_eq22=0, sig_tanh=1, use_dq=0), H)}
    joints = {name: [0.0, 0.0] for name in controllers}        # (q, dq) per plant
    states = {name: () for name in controllers}
    inertia = 0.03
    for k in range(1500):
        t = k * H
        r = ref.get("q_ref", "dq_ref", "ddq_ref")
        d = dist.get("tau")[0]
        for name, ctrl in controllers.items():
            q, dq = joints[name]
            x = tuple(r) + (q, dq)
            ctrl.set(**dict(zip(INPUT_NAMES, x)))
            ctrl.fmu.doStep(t, H)
            tau = ctrl.get("tau")[0]
            c, step = pure[name]
            tau_pure, states[name], _ = step(c, states[name], x)
            assert tau == tau_pure, (name, k)
            a = (tau - d) / inertia
            joints[name] = [q + H * dq + 0.5 * a * H * H, dq + a * H]
        ref.fmu.doStep(t, H)
        dist.fmu.doStep(t, H)
    for name, (q, _) in joints.items():
        assert abs(q - 1.0) < 0.05, name
    # The two PIDs really ran with their own gains.
    assert pid_a.get("kp") == [10.0] and pid_b.get("kp") == [3.0]
    assert abs(joints["pid_a"][0] - joints["pid_b"][0]) > 1e-4


@pytest.mark.parametrize("name, key, value", [("pid", "kp", 42.0), ("ladrc", "wc", 7.0),
                                              ("fntsmc_leso", "k2", 40.0),
                                              ("disturbance", "seed", 17)])
def test_reset_returns_parameters_to_defaults(make, name, key, value):
    inst = make(name)
    default = inst.start(key)
    inst.initialize(**{key: value})
    extra = {} if name != "disturbance" else dict(mode=2)
    inst.set(**extra)
    for k in range(20):
        if name != "disturbance":
            inst.set(**dict(zip(INPUT_NAMES, _inputs(k))))
        inst.fmu.doStep(k * H, H)
    assert inst.get(key) == [value]
    inst.fmu.reset()
    # fmi2Reset re-creates the slave: every parameter is back at its start value and must
    # be applied again by the importer.
    assert inst.get(key) == [default]
    inst.initialize()
    assert inst.get(key) == [default]
    fresh = make(name, "fresh")
    fresh.initialize()
    for k in range(20):
        for i in (inst, fresh):
            if name != "disturbance":
                i.set(**dict(zip(INPUT_NAMES, _inputs(k))))
            else:
                i.set(mode=2)
            i.fmu.doStep(k * H, H)
        outs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
        assert inst.get(*outs) == fresh.get(*outs)


@pytest.mark.parametrize("name, params", [("fntsmc_leso", dict(gamma=2.0)),
                                          ("fntsmc_leso", dict(mbar=-1.0)),
                                          ("ladrc", dict(wo=0.0)),
                                          ("pid", dict(use_dq=3)),
                                          ("joint_reference", dict(mode=1, duration=0.0)),
                                          ("disturbance", dict(mode=5))])
def test_invalid_parameters_fail_at_initialization(make, name, params):
    inst = make(name)
    with pytest.raises(FMICallException):
        inst.initialize(**params)
