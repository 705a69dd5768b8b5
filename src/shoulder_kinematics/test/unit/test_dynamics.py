"""
shoulder_kinematics.dynamics: M, V, G against the Lagrangian, energy, virtual work.

References are built here: the Christoffel-symbol form of V and G = dU/dtheta from central
finite differences of the library's M and U; T and U from the rigid-body formulas with R, the
body angular velocity and the inertia about C computed independently of the library; energy
conservation by a fixed-step RK4 integrator written in this file.

Two mechanisms are tested: the default description, and a "full" one with a non-diagonal
inertia, an off-axis centre of mass and a tilted gravity vector, so that every inertia, COM
and gravity entry of the float-optimised model() is exercised. The description can only put
the COM on the body z axis (com_height), so the off-axis COM comes from a subclass of
ShoulderParameters that overrides com_body and inertia_about_c consistently.
"""
from __future__ import annotations

import copy
import dataclasses
import itertools
import math

import numpy as np
import pytest
from shoulder_description import load_parameters, parameters_from_dict, ShoulderParameters
from shoulder_kinematics.dynamics import (rk4_step, rk4_step_flat, ShoulderDynamics,
                                          solve_spd3)
from shoulder_kinematics.kinematics import ShoulderKinematics
from shoulder_testing.paths import description_yaml
import yaml

YAML = description_yaml()
LIM = math.pi / 6
H = 1e-6
EPS = np.finfo(float).eps

FULL_INERTIA_COM = [[0.05, 0.004, -0.003], [0.004, 0.045, 0.006], [-0.003, 0.006, 0.02]]
FULL_COM = (0.02, -0.015, 0.25)
FULL_GRAVITY = [1.2, -0.8, -9.7]


class _OffAxisParameters(ShoulderParameters):
    """ShoulderParameters with the centre of mass at FULL_COM (body frame)."""

    @property
    def com_body(self) -> np.ndarray:
        c = np.array(FULL_COM)
        c.setflags(write=False)
        return c

    @property
    def inertia_about_c(self) -> np.ndarray:
        c = np.array(FULL_COM)
        i = self.inertia_com + self.mass * (c @ c * np.eye(3) - np.outer(c, c))
        i.setflags(write=False)
        return i


def _full_parameters() -> ShoulderParameters:
    with open(YAML, encoding='utf-8') as f:
        tree = copy.deepcopy(yaml.safe_load(f))
    tree['body']['inertia_com']['value'] = FULL_INERTIA_COM
    tree['body']['mass']['value'] = 3.2
    tree['body']['com_height']['value'] = FULL_COM[2]
    tree['gravity']['value'] = FULL_GRAVITY
    p = parameters_from_dict(tree)
    return _OffAxisParameters(**{f.name: getattr(p, f.name) for f in dataclasses.fields(p)})


@pytest.fixture(scope='module')
def params_default():
    return load_parameters(YAML)


@pytest.fixture(scope='module', params=['default', 'full'])
def case(request, params_default):
    p = params_default if request.param == 'default' else _full_parameters()
    return p, ShoulderDynamics(p)


# ----------------------------------------------------------------------------- references
def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _r_ref(theta):
    return _rz(theta[2]) @ _ry(theta[1]) @ _rx(theta[0])


def _vee(s):
    return np.array([s[2, 1] - s[1, 2], s[0, 2] - s[2, 0], s[1, 0] - s[0, 1]]) / 2.0


def _i_c_ref(p) -> np.ndarray:
    """Inertia about C from the inertia about the COM (parallel-axis theorem), here."""
    c = np.array(p.com_body, dtype=float)
    return np.array(p.inertia_com) + p.mass * (float(c @ c) * np.eye(3) - np.outer(c, c))


def _omega_body_fd(theta, theta_dot):
    """omega_b from [omega_b]x = R^T R_dot, R_dot by central differences along theta_dot."""
    theta, theta_dot = np.asarray(theta), np.asarray(theta_dot)
    rdot = (_r_ref(theta + H * theta_dot) - _r_ref(theta - H * theta_dot)) / (2 * H)
    return _vee(_r_ref(theta).T @ rdot)


def _forms(dyn):
    """(name, M(theta), V(theta, theta_dot), G(theta)) for the float and the numpy forms."""
    return [
        ('model', lambda t: dyn.model(t, np.zeros(3))[0], lambda t, td: dyn.model(t, td)[1],
         lambda t: dyn.model(t, np.zeros(3))[2]),
        ('numpy', dyn.mass_matrix, dyn.coriolis, dyn.gravity),
    ]


def _dm_fd(mass, theta):
    """[dM/dtheta_i for i in 0..2] by central differences."""
    theta = np.asarray(theta, dtype=float)
    out = []
    for i in range(3):
        d = np.zeros(3)
        d[i] = H
        out.append((mass(theta + d) - mass(theta - d)) / (2 * H))
    return out


def _christoffel_v(dm, td):
    """V_k = sum_ij (dM_kj/dtheta_i - 1/2 dM_ij/dtheta_k) td_i td_j."""
    v = np.zeros(3)
    for k, i, j in itertools.product(range(3), repeat=3):
        v[k] += (dm[i][k, j] - 0.5 * dm[k][i, j]) * td[i] * td[j]
    return v


def _christoffel_c(dm, td):
    """C_kj = sum_i Gamma_kij td_i, Gamma_kij = 1/2 (dM_kj/di + dM_ki/dj - dM_ij/dk)."""
    c = np.zeros((3, 3))
    for k, j, i in itertools.product(range(3), repeat=3):
        c[k, j] += 0.5 * (dm[i][k, j] + dm[j][k, i] - dm[k][i, j]) * td[i]
    return c


def _samples(n, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-LIM * scale, LIM * scale, 3), rng.normal(0.0, 1.0, 3))
            for _ in range(n)]


SAMPLES = _samples(200, 31) + [(np.array(c), np.array([0.7, -0.5, 0.9]))
                               for c in itertools.product([-LIM, LIM], repeat=3)]


# ----------------------------------------------------------------------------- mass matrix
def test_mass_matrix_symmetric_positive_definite(case):
    _, dyn = case
    g = np.linspace(-LIM, LIM, 7)
    thetas = list(itertools.product(g, g, g)) + [t for t, _ in _samples(1000, 32)]
    for name, mass, _, _ in _forms(dyn):
        lowest = math.inf
        for t in thetas:
            m = mass(t)
            assert m.shape == (3, 3)
            # rounding only (a few ulps): the numpy form E_b^T I E_b is not bit-symmetric
            assert np.abs(m - m.T).max() <= 1e-15 * np.abs(m).max(), name
            lowest = min(lowest, np.linalg.eigvalsh(m).min())
        assert lowest > 0.0, (name, lowest)


def test_mass_matrix_at_zero_is_inertia_about_c(case):
    p, dyn = case
    for name, mass, _, _ in _forms(dyn):
        np.testing.assert_allclose(mass(np.zeros(3)), p.inertia_about_c, rtol=1e-15, atol=0)
        np.testing.assert_allclose(mass(np.zeros(3)), _i_c_ref(p), rtol=1e-14, atol=1e-16)


def test_model_agrees_with_numpy_forms(case):
    _, dyn = case
    for t, td in SAMPLES + _samples(100, 33, scale=2.5):
        m, v, g = dyn.model(t, td)
        np.testing.assert_allclose(m, dyn.mass_matrix(t), rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(v, dyn.coriolis(t, td), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(g, dyn.gravity(t), rtol=1e-12, atol=1e-13)


def test_forward_dynamics_floats_is_forward_dynamics(case):
    """Eq. 14 in floats (the plants' RK4 stages) against its numpy form, with actuator_torque."""
    _, dyn = case
    rng = np.random.default_rng(34)
    for t, td in SAMPLES:
        forces = rng.uniform(-500.0, 500.0, 4)
        tau_e = rng.normal(0.0, 5.0, 3)
        _, _, jt = dyn.kinematics.jacobians_floats(*t)
        got = dyn.forward_dynamics_floats(t.tolist(), td.tolist(), jt, forces.tolist(),
                                          tau_e.tolist())
        want = dyn.forward_dynamics(t, td, dyn.actuator_torque(t, forces), tau_e)
        # the same terms summed in another order: rounding of the largest one, through M^-1
        scale = np.abs(np.linalg.solve(dyn.mass_matrix(t),
                                       np.abs(dyn.actuator_torque(t, np.abs(forces))))).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=64 * EPS * max(scale, 1.0))


# ----------------------------------------------------------------------------- Coriolis
def test_coriolis_is_the_christoffel_form(case):
    p, dyn = case
    scale = np.linalg.norm(p.inertia_about_c)
    for name, mass, cor, _ in _forms(dyn):
        worst = 0.0
        for t, td in SAMPLES:
            v_ref = _christoffel_v(_dm_fd(mass, t), td)
            v = cor(t, td)
            worst = max(worst, np.linalg.norm(v - v_ref)
                        / max(np.linalg.norm(v_ref), 1e-3 * scale * (td @ td)))
        assert worst < 1e-7, (name, worst)


def test_coriolis_quadratic_in_rate(case):
    _, dyn = case
    for name, _, cor, _ in _forms(dyn):
        for t, td in SAMPLES[:50]:
            np.testing.assert_allclose(cor(t, np.zeros(3)), 0.0, atol=0)
            np.testing.assert_allclose(cor(t, -2.0 * td), 4.0 * cor(t, td), rtol=1e-12,
                                       atol=1e-15)


def test_mdot_minus_2c_is_skew_and_c_reproduces_v(case):
    _, dyn = case
    for name, mass, cor, _ in _forms(dyn):
        for t, td in SAMPLES[:100]:
            dm = _dm_fd(mass, t)
            c = _christoffel_c(dm, td)
            mdot = (mass(t + H * td) - mass(t - H * td)) / (2 * H)   # directly along td
            n = mdot - 2.0 * c
            scale = np.linalg.norm(mdot) + 1e-12
            assert np.linalg.norm(n + n.T) / scale < 1e-7, name
            v = cor(t, td)
            assert np.linalg.norm(c @ td - v) / max(np.linalg.norm(v), 1e-12) < 1e-7, name
            # power identity of the library's V: td . (1/2 Mdot td - V) = 0
            assert abs(td @ (0.5 * mdot @ td - v)) / (np.linalg.norm(mdot) * (td @ td)) < 1e-7


def test_mass_matrix_dot_is_the_derivative_along_the_motion(case):
    _, dyn = case
    worst = 0.0
    for t, td in SAMPLES:
        mdot_fd = (dyn.mass_matrix(t + H * td) - dyn.mass_matrix(t - H * td)) / (2 * H)
        mdot = dyn.mass_matrix_dot(t, td)
        worst = max(worst, np.linalg.norm(mdot - mdot_fd) / (np.linalg.norm(mdot_fd) + 1e-12))
    # central differences: truncation O(H^2), rounding O(eps / H) ~ 1e-10 relative
    assert worst < 1e-7, worst


def test_coriolis_transpose_term_is_c_transpose_theta_dot(case):
    """C^T td from the Christoffel C (built from finite differences of M), and M_dot td - V."""
    _, dyn = case
    for t, td in SAMPLES[:100]:
        c = _christoffel_c(_dm_fd(dyn.mass_matrix, t), td)
        term = dyn.coriolis_transpose_term(t, td)
        ref = c.T @ td
        assert np.linalg.norm(term - ref) / max(np.linalg.norm(ref), 1e-12) < 1e-7
        np.testing.assert_allclose(term, dyn.mass_matrix_dot(t, td) @ td - dyn.coriolis(t, td),
                                   rtol=1e-12, atol=1e-13 * (1.0 + td @ td))


# ----------------------------------------------------------------------------- gravity
def test_gravity_is_gradient_of_potential(case):
    p, dyn = case
    scale = p.mass * np.linalg.norm(p.gravity) * np.linalg.norm(p.com_body)
    thetas = [t for t, _ in SAMPLES] + [t for t, _ in _samples(50, 34, scale=2.5)]
    for name, _, _, grav in _forms(dyn):
        worst = 0.0
        for t in thetas:
            fd = np.array([(dyn.potential_energy(t + H * e) - dyn.potential_energy(t - H * e))
                           / (2 * H) for e in np.eye(3)])
            worst = max(worst, np.linalg.norm(grav(t) - fd) / scale)
        assert worst < 1e-7, (name, worst)


def test_potential_energy_is_height_of_com(case):
    p, dyn = case
    g = np.array(p.gravity)
    for t, _ in SAMPLES:
        com_base = _r_ref(t) @ np.array(p.com_body)
        assert dyn.potential_energy(t) == pytest.approx(-p.mass * float(g @ com_base),
                                                        rel=1e-12, abs=1e-12)


def test_gravity_default_points_down(params_default):
    # platform above the base, COM on the body z axis: at theta = 0 no torque; tilting by a
    # small positive theta_x moves the COM to -y (R e_z = (0, -sin, cos)), gravity pulls further.
    dyn = ShoulderDynamics(params_default)
    np.testing.assert_allclose(dyn.gravity(np.zeros(3)), 0.0, atol=1e-15)
    assert dyn.gravity([0.1, 0.0, 0.0])[0] < 0.0
    assert dyn.gravity([0.0, 0.1, 0.0])[1] < 0.0


# ----------------------------------------------------------------------------- energy
def test_kinetic_energy_from_body_angular_velocity(case):
    p, dyn = case
    i_c = _i_c_ref(p)
    for t, td in SAMPLES:
        wb = _omega_body_fd(t, td)
        t_ref = 0.5 * float(wb @ i_c @ wb)
        assert dyn.kinetic_energy(t, td) == pytest.approx(t_ref, rel=1e-8)
        m = dyn.model(t, td)[0]
        assert 0.5 * float(td @ m @ td) == pytest.approx(t_ref, rel=1e-8)


def _rk4_energy_drift(dyn, x0, duration, h):
    def f(x):
        return np.concatenate([x[3:], dyn.forward_dynamics(x[:3], x[3:], np.zeros(3))])

    def energy(x):
        return dyn.kinetic_energy(x[:3], x[3:]) + dyn.potential_energy(x[:3])

    x = np.array(x0, dtype=float)
    e0 = energy(x)
    drift = 0.0
    travelled = np.zeros(3)
    for _ in range(int(round(duration / h))):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        drift = max(drift, abs(energy(x) - e0))
        travelled = np.maximum(travelled, np.abs(x[:3] - x0[:3]))
    return e0, drift, travelled


def test_energy_is_conserved_without_actuation(case, capsys):
    p, dyn = case
    x0 = np.array([0.2, -0.1, 0.15, 0.5, -0.4, 0.3])
    e0, drift, travelled = _rk4_energy_drift(dyn, x0, duration=2.0, h=1e-4)
    with capsys.disabled():
        print(f'\n[energy, {"full" if isinstance(p, _OffAxisParameters) else "default"}] '
              f'E0 = {e0:.6f} J, max |E - E0| over 2 s = {drift:.3e} J '
              f'({drift / abs(e0):.3e} relative), max |theta - theta0| = {travelled}')
    assert travelled.max() > 0.5          # the body really moves (and falls)
    assert drift / abs(e0) < 1e-6


# ----------------------------------------------------------------------------- actuation
def test_actuator_torque_virtual_work(case):
    p, dyn = case
    kin = ShoulderKinematics(p)
    rng = np.random.default_rng(35)
    for t, td in SAMPLES:
        forces = rng.uniform(*p.force_limits, 4)
        tau = dyn.actuator_torque(t, forces)
        ldot = (kin.lengths(t + H * td) - kin.lengths(t - H * td)) / (2 * H)
        p_act = float(forces @ ldot)
        scale = np.linalg.norm(forces) * np.linalg.norm(ldot)
        assert abs(float(tau @ td) - p_act) / scale < 1e-8


def test_forward_dynamics_satisfies_equation_of_motion(case):
    _, dyn = case
    rng = np.random.default_rng(36)
    for t, td in SAMPLES:
        tau = rng.normal(0.0, 20.0, 3)
        tau_e = rng.normal(0.0, 5.0, 3)
        acc = dyn.forward_dynamics(t, td, tau, tau_e)
        m, v, g = dyn.mass_matrix(t), dyn.coriolis(t, td), dyn.gravity(t)
        lhs = m @ acc + v + g
        np.testing.assert_allclose(lhs, tau - tau_e, rtol=1e-10,
                                   atol=1e-10 * np.linalg.norm(tau - tau_e))
        # no external torque is the same as a zero one; its sign follows seed eq. 14
        np.testing.assert_allclose(dyn.forward_dynamics(t, td, tau),
                                   dyn.forward_dynamics(t, td, tau, np.zeros(3)), rtol=0, atol=0)
        np.testing.assert_allclose(dyn.forward_dynamics(t, td, tau, tau_e),
                                   dyn.forward_dynamics(t, td, tau - tau_e), rtol=1e-12,
                                   atol=1e-12)


def test_forward_dynamics_with_actuator_forces(case):
    p, dyn = case
    rng = np.random.default_rng(37)
    for t, td in SAMPLES[:50]:
        forces = rng.uniform(*p.force_limits, 4)
        tau = dyn.actuator_torque(t, forces)
        acc = dyn.forward_dynamics(t, td, tau)
        np.testing.assert_allclose(dyn.mass_matrix(t) @ acc, tau - dyn.coriolis(t, td)
                                   - dyn.gravity(t), rtol=1e-10, atol=1e-9)


# ----------------------------------------------------------------------------- solve_spd3
def test_solve_spd3_matches_numpy():
    rng = np.random.default_rng(38)
    for _ in range(500):
        a = rng.normal(size=(3, 3))
        m = a @ a.T + 0.1 * np.eye(3)
        b = rng.normal(size=3)
        np.testing.assert_allclose(solve_spd3(m, b), np.linalg.solve(m, b), rtol=1e-9,
                                   atol=1e-9 * np.linalg.norm(np.linalg.solve(m, b)))


@pytest.mark.parametrize('m', [
    np.zeros((3, 3)),
    np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),    # singular
    np.diag([-1.0, 2.0, 3.0]),                                         # det < 0
    -np.eye(3),                                                        # negative definite
])
def test_solve_spd3_raises_on_non_positive_definite(m):
    with pytest.raises(np.linalg.LinAlgError, match='not positive definite'):
        solve_spd3(m, np.ones(3))


@pytest.mark.parametrize('m', [np.diag([-1.0, -2.0, 3.0]),
                               np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, -1.0]])])
def test_solve_spd3_raises_on_indefinite_with_positive_determinant(m):
    assert np.linalg.det(m) > 0.0 and np.linalg.eigvalsh(m).min() < 0.0
    with pytest.raises(np.linalg.LinAlgError, match='not positive definite'):
        solve_spd3(m, np.ones(3))


def test_rk4_step_flat_is_rk4_step_and_fourth_order():
    """
    rk4_step_flat on a flat list against rk4_step on (theta, theta_dot, x) and the exact answer.

    The ODE: theta'' = -w^2 theta (a harmonic oscillator) and x' = -x, whose solution is known.
    Both steppers take the same stages, so they agree to rounding; the classical RK4's global
    error falls as h^4, so halving h divides it by 16 (12..20 allowed: the next term of the
    error's expansion at these step sizes).
    """
    w = 3.0

    def split(th, thd, x):
        return thd, -w * w * th, -x, 1

    def flat(y):
        return [y[1], -w * w * y[0], -y[2]], 1

    def exact(t):
        return [math.cos(w * t), -w * math.sin(w * t), math.exp(-t)]

    errors = []
    for n in (50, 100, 200):
        h = 1.0 / n
        y, a = [1.0, 0.0, 1.0], (np.array([1.0]), np.array([0.0]), np.array([1.0]))
        for _ in range(n):
            y, stop = rk4_step_flat(flat, y, h)
            *a, _ = rk4_step(split, *a, h)
        assert stop == 1
        np.testing.assert_allclose(y, [float(v[0]) for v in a], rtol=0, atol=8 * EPS)
        errors.append(max(abs(u - v) for u, v in zip(y, exact(1.0))))
    for coarse, fine in zip(errors, errors[1:]):
        assert 12.0 < coarse / fine < 20.0, errors
