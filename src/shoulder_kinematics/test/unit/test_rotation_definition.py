"""
R = Rz(theta_z) Ry(theta_y) Rx(theta_x) is defined once (rotation.rotation_entries).

Every use of it agrees with that definition.

The reference here is the product of the three elementary rotations (seed eq. 2), built by
numpy independently of the library. Tolerances: the entries of R lie in [-1, 1] and each is a
sum of at most two products of three factors of magnitude <= 1, so each side carries a
rounding error of a few ulp of 1; 8 eps (1.8e-15) bounds the difference of two such
evaluations without asking for bit-identical arithmetic. Derived quantities scale it by their
own magnitude (lengths in metres, torques in N m).
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from shoulder_description import load_parameters
from shoulder_kinematics import rotation as rot
from shoulder_kinematics.dynamics import ShoulderDynamics
from shoulder_kinematics.kinematics import ShoulderKinematics
from shoulder_testing import paths

EPS = np.finfo(float).eps
TOL = 8 * EPS
PACKAGE_DIR = paths.source('shoulder_kinematics') / 'shoulder_kinematics'
# angles well beyond the workspace: the definition holds for any angles
ANGLES = np.column_stack([np.random.default_rng(71).uniform(-3.1, 3.1, 400),
                          np.random.default_rng(72).uniform(-1.5, 1.5, 400),
                          np.random.default_rng(73).uniform(-3.1, 3.1, 400)])
# inside the workspace (the kinematics and dynamics users)
WORKSPACE = np.random.default_rng(74).uniform(-math.pi / 6, math.pi / 6, (200, 3))


def _elementary(t) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = (math.cos(t[0]), math.sin(t[0]), math.cos(t[1]), math.sin(t[1]),
                              math.cos(t[2]), math.sin(t[2]))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def test_the_definition_is_rz_ry_rx():
    for t in ANGLES:
        np.testing.assert_allclose(rot.rotation_matrix(t), _elementary(t), rtol=0, atol=TOL)


def test_the_definition_works_elementwise_on_arrays():
    c, s = np.cos(ANGLES), np.sin(ANGLES)
    entries = rot.rotation_entries(c[:, 0], s[:, 0], c[:, 1], s[:, 1], c[:, 2], s[:, 2])
    batch = np.stack(entries, axis=-1).reshape(-1, 3, 3)
    for t, r in zip(ANGLES, batch):
        np.testing.assert_allclose(r, _elementary(t), rtol=0, atol=TOL)


def test_kinematics_rotation_is_the_definition(params):
    kin = ShoulderKinematics(params)
    for t in ANGLES:
        np.testing.assert_allclose(np.reshape(kin._rot(*t), (3, 3)), _elementary(t),
                                   rtol=0, atol=TOL)


def _lengths_ref(params, t) -> np.ndarray:
    r = _elementary(t)
    a, u = np.asarray(params.base_points), np.asarray(params.platform_points)
    return np.linalg.norm(u @ r.T - a, axis=1)


def test_ik_single_and_batched_use_the_definition(params):
    kin = ShoulderKinematics(params)
    ref = np.array([_lengths_ref(params, t) for t in WORKSPACE])
    # |l| ~ 0.5 m and the lever arms ~ 0.3 m: an error of TOL in R moves l by < TOL metres
    np.testing.assert_allclose(np.array([kin.lengths(t) for t in WORKSPACE]), ref,
                               rtol=0, atol=4 * TOL)
    np.testing.assert_allclose(kin.lengths_batch(WORKSPACE), ref, rtol=0, atol=4 * TOL)


def test_fk_normal_equations_agree_with_jacobians_and_lengths(params):
    """_normal_equations (FK's loop) and jacobians_floats (the Jacobian API) take R alike."""
    kin = ShoulderKinematics(params)
    rng = np.random.default_rng(75)
    for t in WORKSPACE[:50]:
        measured = _lengths_ref(params, t) + rng.normal(0.0, 1e-5, 4)
        *_, rows = kin._normal_equations(*t, list(measured))
        rows = np.array(rows)
        jt = kin.jacobian_theta(t)
        scale = np.max(np.abs(jt))
        np.testing.assert_allclose(rows[:, :3], jt, rtol=0, atol=16 * EPS * scale)
        np.testing.assert_allclose(rows[:, 3], _lengths_ref(params, t) - measured,
                                   rtol=0, atol=4 * TOL)


def test_dynamics_gravity_uses_the_definition(params):
    dyn = ShoulderDynamics(params)
    mc = params.mass * np.asarray(params.com_body)
    g = np.asarray(params.gravity)
    for t in WORKSPACE:
        g_body = _elementary(t).T @ g
        ref = -rot.body_rate_matrix(t).T @ np.cross(mc, g_body)
        scale = float(np.linalg.norm(mc) * np.linalg.norm(g))      # |m c x g| bound [N m]
        _, _, got = dyn.model(t, np.zeros(3))
        np.testing.assert_allclose(got, ref, rtol=0, atol=16 * EPS * scale)


def test_no_other_copy_of_the_entries_in_the_package():
    """
    Check that R's entries are written out only in rotation.rotation_entries.

    A new inline copy must be named here and checked above.
    """
    pattern = re.compile(r'sz\s*\*\s*sy\s*\*\s*sx\s*\+\s*cz\s*\*\s*cx')   # R[1][1]
    hits = [f'{p.name}:{i + 1}' for p in sorted(PACKAGE_DIR.glob('*.py'))
            for i, line in enumerate(p.read_text().splitlines()) if pattern.search(line)]
    assert hits == ['rotation.py:' + str(_definition_line())], hits


def _definition_line() -> int:
    lines = (PACKAGE_DIR / 'rotation.py').read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith('def rotation_entries'))
    return next(i + 1 for i in range(start, len(lines)) if 'sz * sy * sx + cz * cx' in lines[i])
