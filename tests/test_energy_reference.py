"""Independent reference for the energy model: the paper's Eqs. 1-6 in plain NumPy, and MuJoCo.

Reference (``tests/references.py``, "The energy model of Boscariol et al. 2020"): written from
Section 2 of the paper (Eqs. 1-6, Tables 3-4) and the drive-term placement of docs/model.md,
one sample and one joint at a time in Python floats. Link torques come from Pinocchio's
``pin.rnea`` on the library's own joint trajectory (``q, qd, qdd`` of ``api.time_series``);
nothing of jaxenergy's RNEA, drive or electrical code is used. Per joint i:

    tau_m = (J_m + J_r) n qdd + f_v n qd + (T_C,motor + T_C,reducer) sign(qd) + tau_link / (n eta)
    I = tau_m / k_t,   V = R I + k_b n qd,   W = V I,
    drawn = sum_i max(W_i, 0),   E = trapezoidal rule of drawn on the grid 0, dt, ..., T,

with ``sign`` zero for ``|qd| <= rest_speed`` and the options' variants: ``mode="regeneration"``
(no positive part), ``mode="bus"`` (``max(sum_i W_i, 0)``), ``directional_efficiency`` (divide
by eta while ``tau_link qd >= 0``, multiply by eta otherwise). A second, fully independent
path replaces the library's ``qd, qdd`` by the Jacobian solution of the tool's trapezoidal
speed law (``references.path_joint_rates``), so the energy is rebuilt from ``q`` alone.

Tolerances (float64): 1e-10 relative, for the energy and, against the largest magnitude
of each quantity (currents and powers cross zero), for the per-joint motor torques,
currents, voltages, powers and the drawn power. Measured (2-core CPU, float64): at most
2.1e-15 relative for the energy and 8e-16 for the series (voltages 1.4e-13 V on 3.2e2 V);
Pinocchio's and jaxenergy's RNEA differ by ~1e-14 Nm. 1e-10 leaves five orders of magnitude
for other BLAS builds and compilers, and is far below any term of the model: the smallest,
the viscous friction f_v n qd, reaches 1e-2 Nm on motor torques of ~1 Nm.

MuJoCo's DC motor (``<dcmotor>``: added in MuJoCo 3.7, its ``ff`` input in 3.12; written and
measured with mujoco 4.0.1; an older MuJoCo fails these tests, naming its version).
What it represents, and how the checks below use it (the per-joint motors are six
independent hinges; each check reads MuJoCo's own outputs at the library's sampled states):

* The electrical law (Eqs. 2-3), but with ONE motor constant: with ``motorconst="Kt Ke"``
  both positive MuJoCo uses ``K = sqrt(Kt Ke)`` for the torque and the back-emf, while the
  paper's Table 3 has k_t != k_b (1.05 Nm/A vs 0.61 V s/rad; 0.34 vs 0.20). So each side is
  checked with the real UR5 constants separately, with one constant zero (then ``K`` is
  the other): back-emf side ``K = k_b``, voltage input: MuJoCo's current
  ``(V - K gear qd) / R`` equals our I, and with an inductance (the current becomes MuJoCo's
  activation state) the circuit equation's residual ``act_dot`` vanishes at ``act = I``;
  torque side ``K = k_t``, torque-feedforward input (``input="ff"``, MuJoCo >= 3.12):
  ``act_dot = (tau_m / K - I) / te`` vanishes and the force ``K I`` equals our tau_m.
* The gear: MuJoCo's ``gear`` is our n (actuator velocity ``n qd``, joint force ``n x force``),
  and the actuator's ``armature`` and ``damping`` are reflected with gear^2, i.e. the motor-side
  ``(J_m + J_r) n qdd`` and ``f_v n qd`` of Eq. 1: checked end to end by forward dynamics.
* Coulomb friction: only as LuGre friction (a bristle state); at the bristle's steady sliding
  state, with static = Coulomb level (no Stribeck), LuGre is exactly ``T_C sign(motor speed)``.
  The test sets the bristle to that state (zero for joints in the dead band) and checks
  MuJoCo finds it stationary; the dead band itself is our choice, not MuJoCo's.
* NOT representable: the reducer efficiency (no transmission efficiency in MuJoCo; ``gear``
  is lossless) and hence directional efficiency, and ``k_t != k_b`` in one actuator. The
  end-to-end forward-dynamics check therefore runs on a what-if robot with ``eta = 1`` and
  ``k_b = k_t`` (a Robot is a traced argument: the same compiled time series), and the
  efficiency terms are checked by the NumPy reference alone.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from references import (paper_drawn, paper_grid, paper_link_torques, paper_motor_sample, paper_series, paper_sign,
                        paper_trapezoid, path_joint_rates)

from jaxenergy import api
from jaxenergy.drive import DriveOptions
from jaxenergy.electrical import EnergyOptions
from jaxenergy.robot import ur5
from jaxenergy.taskfile import load_builtin

ROBOT = ur5()
EXACT = EnergyOptions()
VARIANTS = {
    "regeneration": EnergyOptions(mode="regeneration"),
    "bus": EnergyOptions(mode="bus"),
    "directional": EnergyOptions(drive=DriveOptions(directional_efficiency=True)),
}
REL = 1e-10          # see the module docstring: measured <= 2.1e-15
SERIES = ("tau_m", "current", "voltage", "power", "drawn")


def poly5_params(task) -> list:
    """A non-trivial poly5 profile inside the bounds (nominal +/- pi/9): pitch and yaw both move."""
    p, y = task.nominal[1], task.nominal[2]
    return [p + 0.25, p - 0.2, y - 0.3, y + 0.15]


# Default suite: both tasks at nominal orientation (the compiled functions are shared with
# tests/test_paper_tasks.py) and one poly5 profile; test case 2's poly5 and the options'
# time series are in the slow suite (each (task, kind, options) is one ~5 s compile here).
CASES = [("paper-tc1", "none"), ("paper-tc2", "none"), ("paper-tc1", "poly5")]
SLOW_CASES = [("paper-tc2", "poly5")]
ALL_CASES = CASES + SLOW_CASES


def _options(options: EnergyOptions) -> tuple:
    """The options argument of an ``api`` call: none for the default, so that the call hits the
    compiled function of tests/test_paper_tasks.py (``jax.jit`` keys an omitted static
    argument and an explicitly passed default differently: measured, a second compile)."""
    return () if options == EXACT else (options,)


class Case:
    """One (task, profile) evaluated by the library and by the reference (numpy arrays)."""

    def __init__(self, name: str, kind: str):
        self.task = load_builtin(name)
        self.kind = kind
        self.params = jnp.asarray(poly5_params(self.task) if kind == "poly5" else [], dtype=jnp.float64)
        t, _, s = jax.device_get(api.time_series(ROBOT, self.params, self.task, kind))  # default options
        self.t_lib, self.lib = np.asarray(t), s
        self.t = paper_grid(self.task)
        self.q, self.qd, self.qdd = (np.asarray(x) for x in (s.q, s.qd, s.qdd))
        self.tau_link = paper_link_torques(ROBOT, self.q, self.qd, self.qdd)
        self._ref = {}

    def ref(self, options: EnergyOptions = EXACT) -> dict:
        if options not in self._ref:
            self._ref[options] = paper_series(ROBOT, self.qd, self.qdd, self.tau_link, options)
        return self._ref[options]

    def ref_energy(self, options: EnergyOptions = EXACT) -> float:
        return paper_trapezoid(self.t, self.ref(options)["drawn"])

    def lib_energy(self, options: EnergyOptions = EXACT) -> float:
        return float(api.evaluate_params(ROBOT, self.params, self.task, self.kind, *_options(options)).energy)


@pytest.fixture(scope="module")
def cases():
    """Lazily built :class:`Case` objects, one per (task, kind), shared by the whole module."""
    store = {}

    def get(name, kind):
        if (name, kind) not in store:
            store[name, kind] = Case(name, kind)
        return store[name, kind]

    return get


def _assert_series_close(lib, ref: dict, label: str):
    """Each quantity within REL of its largest magnitude (a scale: currents cross zero)."""
    for key in SERIES:
        a, b = np.asarray(getattr(lib, key)), ref[key]
        scale = np.abs(b).max()
        assert scale > 0, (label, key)
        err = np.abs(a - b).max()
        assert err <= REL * scale, f"{label}: {key} differs by {err:.3e} (scale {scale:.3e})"


def _check_case(case: Case):
    label = f"{case.task.name}/{case.kind}"
    assert bool(np.all(case.lib.valid)), label
    # the library's grid is the paper's: 0, dt, ..., T
    np.testing.assert_allclose(case.t_lib, case.t, rtol=0, atol=1e-15)
    ref = case.ref()
    _assert_series_close(case.lib, ref, label)
    e_ref, e_lib = case.ref_energy(), case.lib_energy()
    assert e_lib == pytest.approx(e_ref, rel=REL), (label, e_lib, e_ref)
    # not a trivial comparison: real loads, and motors that brake (the positive part matters)
    assert np.abs(case.tau_link).max() > 10.0
    assert (ref["power"] < -1.0).any() and (ref["power"] > 100.0).any()
    assert e_ref - paper_trapezoid(case.t, ref["power"].sum(axis=1)) > 1.0, label


@pytest.mark.parametrize("name,kind", CASES)
def test_series_and_energy_equal_the_reference(cases, name, kind):
    """Motor torques, currents, voltages, per-joint powers, drawn power and energy (Eqs. 1-6)."""
    _check_case(cases(name, kind))


@pytest.mark.slow
@pytest.mark.parametrize("name,kind", SLOW_CASES)
def test_series_and_energy_equal_the_reference_slow(cases, name, kind):
    _check_case(cases(name, kind))


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_option_variants_energy_equal_the_reference(cases, variant):
    """Regeneration, bus sharing and directional efficiency on test case 1's poly5 profile.

    The reference recomputes Eqs. 1-6 under the variant from the same joint trajectory; the
    four energies of this case are distinct (the options change the figure by >= 4 J here)."""
    case = cases("paper-tc1", "poly5")
    options = VARIANTS[variant]
    e_ref = case.ref_energy(options)
    assert abs(e_ref - case.ref_energy()) > 4.0
    assert case.lib_energy(options) == pytest.approx(e_ref, rel=REL)


@pytest.mark.slow
@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("name,kind", ALL_CASES)
def test_option_variants_series_equal_the_reference(cases, name, kind, variant):
    """Every case, every variant: the whole time series and the energy."""
    case = cases(name, kind)
    options = VARIANTS[variant]
    _, _, s = jax.device_get(api.time_series(ROBOT, case.params, case.task, kind, options))
    np.testing.assert_array_equal(np.asarray(s.qdd), case.qdd)  # the options do not touch kinematics
    ref = case.ref(options)
    _assert_series_close(s, ref, f"{name}/{kind}/{variant}")
    assert case.lib_energy(options) == pytest.approx(case.ref_energy(options), rel=REL)


def test_reference_variants_by_hand():
    """The reference's option logic on one hand-made instant (numbers worked out on paper)."""
    robot = dataclasses.replace(
        ROBOT, gear_ratio=np.full(6, 10.0), reducer_eta=np.full(6, 0.5), motor_Jm=np.full(6, 0.01),
        reducer_Jr=np.full(6, 0.01), motor_fv=np.full(6, 0.1), motor_Tc=np.full(6, 0.2), reducer_Tc=np.full(6, 0.3),
        motor_kt=np.full(6, 2.0), motor_kb=np.full(6, 0.5), motor_R=np.full(6, 4.0))
    tau_link = np.array([10.0, 10.0, -10.0, 0.0, 5.0, 0.0])
    qd = np.array([1.0, -1.0, 1.0, 5e-5, 0.0, -2.0])
    qdd = np.array([0.0, 0.0, 0.0, 0.0, 3.0, 0.0])
    out = paper_motor_sample(robot, tau_link, qd, qdd, EXACT)
    # joint 1: f_v n qd + T_C + tau_link / (n eta) = 0.1*10*1 + 0.5 + 10/(10*0.5) = 3.5 Nm;
    # joint 4 in the dead band (|qd| <= 1e-4): viscous only, 0.1*10*5e-5 = 5e-5 Nm;
    # joint 5 at rest, accelerating: (J_m + J_r) n qdd + load = 0.02*10*3 + 1 = 1.6 Nm
    np.testing.assert_allclose(out["tau_m"], [3.5, 0.5, -0.5, 5e-5, 1.6, -2.5], rtol=1e-14)
    np.testing.assert_allclose(out["current"], out["tau_m"] / 2.0, rtol=1e-14)
    np.testing.assert_allclose(out["voltage"], 4.0 * out["current"] + 0.5 * 10.0 * qd, rtol=1e-14)
    np.testing.assert_allclose(out["power"], out["voltage"] * out["current"], rtol=1e-14)
    directional = paper_motor_sample(robot, tau_link, qd, qdd, VARIANTS["directional"])
    # joint 2 back-drives (10 * -1 < 0): load 10 * 0.5 / 10 = 0.5 instead of 2; joint 3 likewise
    np.testing.assert_allclose(directional["tau_m"], [3.5, -1.0, 1.0, 5e-5, 1.6, -2.5], rtol=1e-14)
    assert paper_drawn([3.0, -5.0, 1.0], "per_motor") == 4.0
    assert paper_drawn([3.0, -5.0, 1.0], "regeneration") == -1.0
    assert paper_drawn([3.0, -5.0, 1.0], "bus") == 0.0 and paper_drawn([3.0, -1.0], "bus") == 2.0
    assert paper_trapezoid([0.0, 0.5, 1.0], [0.0, 2.0, 0.0]) == 1.0
    assert paper_sign(1e-4, 1e-4) == 0.0 and paper_sign(-2e-4, 1e-4) == -1.0 and paper_sign(1e-20, 0.0) == 1.0


@pytest.mark.parametrize("name", ["paper-tc1", "paper-tc2"])
def test_energy_from_q_alone(cases, name):
    """Joint rates from the tool's speed law and Pinocchio's Jacobian (not the library's AD
    derivatives) reproduce the library's qd, qdd and, through the reference, its energy."""
    case = cases(name, "none")
    qd, qdd = path_joint_rates(ROBOT, case.task, case.t, case.q)
    # measured 3e-15 rad/s and 3e-14 rad/s^2 (on 4.1 rad/s, 39 rad/s^2)
    np.testing.assert_allclose(case.qd, qd, rtol=0, atol=1e-10 * np.abs(qd).max())
    np.testing.assert_allclose(case.qdd, qdd, rtol=0, atol=1e-10 * np.abs(qdd).max())
    tau_link = paper_link_torques(ROBOT, case.q, qd, qdd)
    e = paper_trapezoid(case.t, paper_series(ROBOT, qd, qdd, tau_link, EXACT)["drawn"])
    assert case.lib_energy() == pytest.approx(e, rel=REL)


# ---------------------------------------------------------------------------------------
# MuJoCo's DC motor (see the module docstring for what it represents).

MJ_VERSION = tuple(int(x) for x in mujoco.__version__.split(".")[:2])
HAS_DCMOTOR = hasattr(mujoco.mjtGain, "mjGAIN_DCMOTOR")
TE = 1e-3          # electrical time constant L / R [s] of the inductive variants
I_BODY = 0.01      # inertia of each dummy hinge body about its axis [kg m^2]
# LuGre bristle stiffness [Nm/rad] and damping [Nm s/rad]; the time step [s] of the
# forward-dynamics model. MuJoCo computes a dcmotor's force from the activation after one
# step (``actearly`` cannot be off for dcmotor): at the steady sliding state that is the
# same state, but a joint in the dead band (bristle 0, speed up to 1e-4 rad/s) would feel
# stiffness x step x motor speed; with these values that is below 1e-11 Nm.
LUGRE_STIFFNESS, LUGRE_DAMPING, MJ_STEP = 1.0, 0.0, 1e-9


def _need_dcmotor(min_version=(3, 7)):
    # the dev extras pin a MuJoCo that has them (constraints.txt): an older one fails, not skips
    assert HAS_DCMOTOR and MJ_VERSION >= min_version, (
        f"mujoco {mujoco.__version__}: the <dcmotor> features used here need MuJoCo >= {'.'.join(map(str, min_version))}")


def _hinges_xml(actuators: str, timestep: float = 0.002) -> str:
    bodies = "".join(
        f'<body name="b{i}"><joint name="j{i}" type="hinge" axis="0 0 1"/>'
        f'<inertial pos="0 0 0" mass="1" diaginertia="{I_BODY} {I_BODY} {I_BODY}"/></body>'
        for i in range(6))
    return (f'<mujoco><option gravity="0 0 0" timestep="{timestep!r}"/><worldbody>{bodies}</worldbody>'
            f"<actuator>{actuators}</actuator></mujoco>")


def _p(robot, name, i):
    return float(np.asarray(getattr(robot, name))[i])


def _states(case: Case, step: int = 3):
    """Every ``step``-th sample of a case: (k, qd, current, voltage, tau_m) of the library."""
    s = case.lib
    for k in range(0, len(case.t), step):
        yield k, np.asarray(s.qd[k]), np.asarray(s.current[k]), np.asarray(s.voltage[k]), np.asarray(s.tau_m[k])


@pytest.mark.parametrize("name,kind", CASES)
def test_dcmotor_back_emf_side_gives_our_current(cases, name, kind):
    """K = k_b, voltage input, the UR5's R and gear: MuJoCo's current from our voltage is our current.

    Stateless motor: MuJoCo's current is its force / K = (V - K gear qd) / R. Inductive motor
    (the current is MuJoCo's activation): at act = our I the circuit residual act_dot is zero,
    i.e. V = R I + k_b n qd holds in MuJoCo's own circuit equation (inductance neglected)."""
    _need_dcmotor()
    case = cases(name, kind)
    acts = []
    for i in range(6):
        common = (f'joint="j{i}" gear="{_p(ROBOT, "gear_ratio", i)!r}" resistance="{_p(ROBOT, "motor_R", i)!r}" '
                  f'motorconst="0 {_p(ROBOT, "motor_kb", i)!r}"')
        acts.append(f'<dcmotor name="s{i}" {common}/><dcmotor name="l{i}" {common} inductance="0 {TE!r}"/>')
    model = mujoco.MjModel.from_xml_string(_hinges_xml("".join(acts)))
    data = mujoco.MjData(model)
    stateless, inductive = np.arange(0, 12, 2), np.arange(1, 12, 2)
    np.testing.assert_array_equal(model.actuator_gainprm[:, 1], np.repeat(np.asarray(ROBOT.motor_kb), 2))
    adr = model.actuator_actadr[inductive]
    kb = np.asarray(ROBOT.motor_kb)
    R = np.asarray(ROBOT.motor_R)
    i_scale = np.abs(case.lib.current).max()
    v_scale = np.abs(case.lib.voltage).max()
    worst_i = worst_v = 0.0
    for _, qd, current, voltage, _ in _states(case):
        data.qvel[:] = qd
        data.ctrl[stateless] = voltage
        data.ctrl[inductive] = voltage
        data.act[adr] = current
        mujoco.mj_forward(model, data)
        worst_i = max(worst_i, np.abs(data.actuator_force[stateless] / kb - current).max())
        worst_v = max(worst_v, np.abs(R * TE * data.act_dot[adr]).max())   # volts: V - R I - K n qd
        np.testing.assert_allclose(data.actuator_velocity[stateless], ROBOT.gear_ratio * qd, rtol=1e-15, atol=0)
    # measured: 8e-15 A on 1.8 A and 1.1e-13 V on 3.2e2 V
    assert worst_i <= REL * i_scale, worst_i
    assert worst_v <= REL * v_scale, worst_v


@pytest.mark.parametrize("name,kind", CASES)
def test_dcmotor_torque_side_gives_our_torque(cases, name, kind):
    """K = k_t, torque-feedforward input tau_m, inductive: MuJoCo's current K^-1 tau_m is our I
    (its act_dot vanishes at act = I) and its force K I is our motor torque (Eq. 2)."""
    _need_dcmotor((3, 12))
    case = cases(name, kind)
    acts = "".join(
        f'<dcmotor name="m{i}" joint="j{i}" input="ff" gear="{_p(ROBOT, "gear_ratio", i)!r}" '
        f'resistance="{_p(ROBOT, "motor_R", i)!r}" motorconst="{_p(ROBOT, "motor_kt", i)!r} 0" inductance="0 {TE!r}"/>'
        for i in range(6))
    model = mujoco.MjModel.from_xml_string(_hinges_xml(acts))
    data = mujoco.MjData(model)
    np.testing.assert_array_equal(model.actuator_gainprm[:, 1], np.asarray(ROBOT.motor_kt))
    adr = model.actuator_actadr
    i_scale = np.abs(case.lib.current).max()
    t_scale = np.abs(case.lib.tau_m).max()
    worst_i = worst_t = 0.0
    for _, qd, current, _, tau_m in _states(case):
        data.qvel[:] = qd
        data.ctrl[:] = tau_m
        data.act[adr] = current
        mujoco.mj_forward(model, data)
        worst_i = max(worst_i, np.abs(TE * data.act_dot[adr]).max())   # amperes: tau_m / k_t - I
        worst_t = max(worst_t, np.abs(data.actuator_force - tau_m).max())
    # measured: 1.6e-14 A on 1.8 A, 1.4e-14 Nm on 1.9 Nm
    assert worst_i <= REL * i_scale, worst_i
    assert worst_t <= REL * t_scale, worst_t


def _what_if_robot():
    """The UR5 with what one MuJoCo dcmotor per joint can represent: eta = 1 and k_b = k_t."""
    return dataclasses.replace(ROBOT, reducer_eta=np.ones(6), motor_kb=np.asarray(ROBOT.motor_kt))


@pytest.mark.parametrize("name,kind", CASES)
def test_dcmotor_forward_dynamics_reproduce_our_accelerations(cases, name, kind):
    """Eq. 1's drive terms with MuJoCo's gear, reflected armature/damping and LuGre (Coulomb).

    What-if robot (eta = 1, k_b = k_t); one voltage-commanded dcmotor per hinge with
    ``armature = J_m + J_r``, ``damping = f_v`` (MuJoCo reflects both with gear^2), LuGre
    Coulomb level ``T_C,motor + T_C,reducer``. The hinge carries the link load as an applied
    force ``-tau_link`` (Pinocchio) and the dummy body's own inertia torque ``+I_body qdd``.
    With our voltage as the control, MuJoCo's forward dynamics must return our qdd."""
    _need_dcmotor()
    case = cases(name, kind)
    robot = _what_if_robot()
    _, _, s = jax.device_get(api.time_series(robot, case.params, case.task, kind))
    s = jax.tree_util.tree_map(np.asarray, s)
    np.testing.assert_array_equal(s.qdd, case.qdd)  # a traced robot: same kinematics, same kernel
    # the what-if robot through the library equals the reference too
    _assert_series_close(s, paper_series(robot, case.qd, case.qdd, case.tau_link, EXACT), f"{name}/{kind}/what-if")
    coulomb = np.asarray(robot.motor_Tc) + np.asarray(robot.reducer_Tc)
    acts = "".join(
        f'<dcmotor name="m{i}" joint="j{i}" gear="{_p(robot, "gear_ratio", i)!r}" '
        f'resistance="{_p(robot, "motor_R", i)!r}" '
        f'motorconst="{_p(robot, "motor_kt", i)!r} {_p(robot, "motor_kb", i)!r}" '
        f'armature="{_p(robot, "motor_Jm", i) + _p(robot, "reducer_Jr", i)!r}" damping="{_p(robot, "motor_fv", i)!r}" '
        f'lugre="{LUGRE_STIFFNESS!r} {LUGRE_DAMPING!r} {float(coulomb[i])!r} {float(coulomb[i])!r} 0.01"/>'
        for i in range(6))
    model = mujoco.MjModel.from_xml_string(_hinges_xml(acts, MJ_STEP))
    data = mujoco.MjData(model)
    adr = model.actuator_actadr
    rest = EXACT.drive.rest_speed
    qdd_scale = np.abs(case.qdd).max()
    worst_qdd = worst_bristle = 0.0
    for k in range(0, len(case.t), 3):
        qd, qdd = case.qd[k], case.qdd[k]
        data.qvel[:] = qd
        data.ctrl[:] = s.voltage[k]
        sgn = np.array([paper_sign(w, rest) for w in qd])
        data.act[adr] = coulomb * sgn / LUGRE_STIFFNESS       # LuGre's steady sliding deflection
        data.qfrc_applied[:] = I_BODY * qdd - case.tau_link[k]
        mujoco.mj_forward(model, data)
        worst_qdd = max(worst_qdd, np.abs(data.qacc - qdd).max())
        moving = sgn != 0
        worst_bristle = max(worst_bristle, np.abs(data.act_dot[adr][moving]).max(initial=0.0))
        # MuJoCo's force is the electromagnetic torque K I less the LuGre (Coulomb) friction
        np.testing.assert_allclose(data.actuator_force, s.tau_m[k] - coulomb * sgn, rtol=0,
                                   atol=REL * np.abs(s.tau_m).max())
    # measured: 1.5e-12 rad/s^2 on 65 rad/s^2, force 1.5e-14 Nm; the bristle is stationary
    # (6e-14 rad/s: its rate is the sum of two terms of size |motor speed|)
    assert worst_qdd <= REL * qdd_scale, worst_qdd
    assert worst_bristle <= REL * np.abs(np.asarray(robot.gear_ratio) * case.qd).max(), worst_bristle


def test_dcmotor_cannot_hold_two_motor_constants():
    """What MuJoCo does with k_t != k_b (Table 3): one constant, their geometric mean."""
    _need_dcmotor()
    kt, kb = _p(ROBOT, "motor_kt", 0), _p(ROBOT, "motor_kb", 0)
    model = mujoco.MjModel.from_xml_string(_hinges_xml(
        "".join(f'<dcmotor joint="j{i}" resistance="9" motorconst="{kt!r} {kb!r}"/>' for i in range(6))))
    assert model.actuator_gainprm[0, 1] == pytest.approx(math.sqrt(kt * kb), rel=1e-15)
    assert abs(model.actuator_gainprm[0, 1] - kt) > 0.2 and abs(model.actuator_gainprm[0, 1] - kb) > 0.1

