"""report: figures and figures of merit of one recorded scenario run.

    ros2 run shoulder_sim report DIR [--scenario FILE]

Reads DIR/recording.mcap (the recorder's output) and DIR/scenario.yaml (or FILE), writes
DIR/figures/{tracking,tracking_error,impedance_residual,external_torque}.png and
DIR/summary.json, prints where they are and a PASS/FAIL table. Exit code 0: every figure of
merit passes; 1: at least one fails; 2: unusable input (a file or a topic missing, a corrupt
recording, a bad scenario), with a message naming what is missing.

Figures of merit, per axis theta_x, theta_y, theta_z (e = theta_d - theta_estimated):
  free motion      RMS and max |e| before the first pulse starts (whole run without pulses);
                   pass: max |e| <= free_motion_max_abs_rad.
  steady error     mean e over the last steady_window_s of the first pulse vs the eq. 21
                   prediction K_D^-1 tau_bar (tau_bar: mean generalized tau_e over the same
                   second); pass: relative error <= steady_error_rel.
  overshoot        (peak of e in the contact window in the direction of the steady error -
                   steady) / |steady| vs exp(-pi zeta / sqrt(1 - zeta^2)) (a step; for a pulse
                   with a smooth rise the target model's simulated overshoot is the prediction);
                   pass: inside the band of overshoots that the damping-ratio tolerance
                   implies, [OS(zeta (1 + damping_ratio_rel)), OS(zeta (1 - damping_ratio_rel))]
                   relative to OS(zeta) (for zeta = 0.5 and 5 %: 14.4 % .. 18.3 %).
  omega_n, zeta    fitted to the recorded error response with the model
                   e'' = omega_n^2 (tau_e / k - e) - 2 zeta omega_n e' driven by the recorded
                   generalized tau_e (free omega_n, zeta, k; initial e, e' from the data),
                   over [pulse start - fit_lead_s, min(end of run, pulse end + fit_tail_s)];
                   pass: relative deviation from the target <= *_rel.
  residual         RMS of the recorded eq. 21 residual over the run; pass: <= residual_rms_frac
                   times the largest |tau_e| (generalized, any axis; 1 N m without torque).
An axis the pulse does not load (|tau_bar| below 1e-3 of the largest) has no contact figures
of merit (not applicable), nor has any axis in a scenario without pulses.

The analysis functions (`fit_second_order`, `simulate_second_order`, `analyse`, ...) are pure
numpy/scipy; no rclpy is imported.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any, Sequence

import numpy as np

TOLERANCES: dict[str, dict[str, float]] = {
    # scenario.noise_enabled false
    'noise_free': {
        'natural_frequency_rel': 0.05,      # |fitted omega_n - target| / target
        'damping_ratio_rel': 0.05,          # |fitted zeta - target| / target
        'steady_error_rel': 0.02,           # |mean e - K_D^-1 tau_bar| / |K_D^-1 tau_bar|
        'free_motion_max_abs_rad': 0.002,   # max |e| before the first pulse
        'residual_rms_frac': 0.05,          # RMS(eq. 21 residual) / max |tau_e|
    },
    # scenario.noise_enabled true
    'noisy': {
        'natural_frequency_rel': 0.10,
        'damping_ratio_rel': 0.10,
        'steady_error_rel': 0.10,
        'free_motion_max_abs_rad': 0.005,
        'residual_rms_frac': 0.50,
    },
}
ANALYSIS = {
    'steady_window_s': 1.0,             # last part of the contact window averaged
    'fit_lead_s': 0.5,                  # the fit starts this long before the pulse
    'fit_tail_s': 4.0,                  # ... and ends this long after it (or at the run's end)
    'residual_scale_without_torque_nm': 1.0,
    'unloaded_axis_fraction': 1e-3,     # |tau_bar_i| below this x max |tau_bar|: axis unloaded
    'initial_slope_window_s': 0.01,     # e(0), e'(0) of the fit: line fit over this long
}
AXES = ('theta_x', 'theta_y', 'theta_z')
FIGURES = ('tracking.png', 'tracking_error.png', 'impedance_residual.png', 'external_torque.png')
REQUIRED_TOPICS = ('platform_state', 'impedance_error', 'impedance_residual')
TOPICS_READ = ('platform_state', 'sim/true_state', 'impedance_error', 'impedance_residual',
               'external_torque')


class InputError(ValueError):
    """Unusable input: the message names what is missing or wrong (exit code 2)."""


# --------------------------------------------------------------------------------------------
# Second-order model and its fit
# --------------------------------------------------------------------------------------------

def predicted_overshoot(zeta: float) -> float:
    """Step-response overshoot of a second-order system: exp(-pi zeta / sqrt(1 - zeta^2))."""
    zeta = float(zeta)
    if zeta >= 1.0:
        return 0.0
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def _discretise(omega_n: float, zeta: float, k: float, dt: float):
    """Exact zero-order-hold discretisation of x = (e, e'), input tau: (Ad, Bd).

    Closed form of expm(A dt) for A = [[0, 1], [-w^2, -2 zeta w]]:
    e^{s dt} (c I + h (A - s I)), s = -zeta w, q^2 = w^2 (zeta^2 - 1), c = cosh(q dt),
    h = sinh(q dt) / q (cos / sin for q^2 < 0, series near q = 0); and since
    x* = (tau / k, 0) is the equilibrium for a constant tau, Bd tau = (I - Ad) x*.
    """
    w, z = float(omega_n), float(zeta)
    s = -z * w
    x2 = (w * w * (z * z - 1.0)) * dt * dt          # (q dt)^2, signed
    if abs(x2) < 1e-8:
        c = 1.0 + x2 / 2.0 + x2 * x2 / 24.0
        h = dt * (1.0 + x2 / 6.0 + x2 * x2 / 120.0)
    elif x2 > 0.0:
        x = math.sqrt(x2)
        c, h = math.cosh(x), math.sinh(x) / x * dt
    else:
        x = math.sqrt(-x2)
        c, h = math.cos(x), math.sin(x) / x * dt
    g = math.exp(s * dt)
    ad = g * np.array([[c + h * z * w, h],
                       [-h * w * w, c - h * z * w]])
    bd = (np.eye(2) - ad)[:, 0] / float(k)
    return ad, bd


def _responses(tau, x0, omega_n, zeta, dt):
    """(free response from x0, forced response to tau for k = 1) on a uniform grid."""
    from scipy.signal import lfilter
    ad, bd = _discretise(omega_n, zeta, 1.0, dt)
    a1, a2 = -np.trace(ad), np.linalg.det(ad)
    den = np.array([1.0, a1, a2])
    forced = lfilter([0.0, bd[0], ad[0, 1] * bd[1] - ad[1, 1] * bd[0]], den, tau)
    n = len(tau)
    drive = np.zeros(n)
    y0 = float(x0[0])
    if n:
        drive[0] = y0
    if n > 1:
        drive[1] = float((ad @ np.asarray(x0, float))[0]) + a1 * y0
    free = lfilter([1.0], den, drive)
    return free, forced


def simulate_second_order(t, tau, omega_n, zeta, k, e0=0.0, de0=0.0) -> np.ndarray:
    """e(t) of m e'' + b e' + k e = tau(t) with omega_n, zeta, static stiffness k.

    i.e. e'' = omega_n^2 (tau / k - e) - 2 zeta omega_n e'; tau held constant between samples
    (zero-order hold, exact discretisation); t must be (nearly) uniform.
    """
    t = np.asarray(t, float)
    tau = np.asarray(tau, float)
    dt = _uniform_dt(t)
    free, forced = _responses(tau, (e0, de0), float(omega_n), float(zeta), dt)
    return free + forced / float(k)


def _uniform_dt(t) -> float:
    if len(t) < 2:
        return 1.0
    d = np.diff(t)
    dt = float(np.median(d))
    if dt <= 0.0 or np.max(np.abs(d - dt)) > 0.01 * dt:
        raise ValueError('simulate_second_order: the time grid is not uniform; resample first')
    return dt


def _initial_state(t, e, window_s: float):
    """e and e' at t[0] from a straight line fitted over the first window_s."""
    n = max(3, int(round(window_s / max(t[1] - t[0], 1e-12))) + 1) if len(t) > 2 else len(t)
    n = min(n, len(t))
    if n < 2:
        return float(e[0]), 0.0
    slope, intercept = np.polyfit(t[:n] - t[0], e[:n], 1)
    return float(intercept), float(slope)


def fit_second_order(t, e, tau, k_guess, omega_guess: float | None = None,
                     zeta_guess: float | None = None, e0: float | None = None,
                     de0: float | None = None,
                     initial_slope_window_s: float = ANALYSIS['initial_slope_window_s']) -> dict:
    """Fit omega_n, zeta, k of e'' = omega_n^2 (tau / k - e) - 2 zeta omega_n e' to e(t).

    t uniform [s], e [rad], tau [N m] (the recorded generalized torque); e0, de0 default to a
    line fit over the first initial_slope_window_s of the data. A coarse grid over
    (omega_n, zeta), with the best k solved linearly for each, seeds
    scipy.optimize.least_squares on (log omega_n, log zeta, log k).
    Returns omega_n [rad/s], zeta, k [N m/rad], e0, de0, rms_residual [rad], r2, success,
    message, nfev.
    """
    from scipy.optimize import least_squares

    t = np.asarray(t, float)
    e = np.asarray(e, float)
    tau = np.asarray(tau, float)
    if not (len(t) == len(e) == len(tau)) or len(t) < 10:
        raise ValueError('fit_second_order: t, e, tau must have the same length (>= 10)')
    dt = _uniform_dt(t)
    if e0 is None or de0 is None:
        f0, fd0 = _initial_state(t, e, initial_slope_window_s)
        e0 = f0 if e0 is None else e0
        de0 = fd0 if de0 is None else de0
    x0 = (float(e0), float(de0))
    scale = max(float(np.std(e)), float(np.max(np.abs(e))) * 1e-3, 1e-12)

    # Coarse grid: for fixed (omega_n, zeta) the response is linear in 1/k.
    nyquist = math.pi / dt
    omegas = np.geomspace(0.2, min(2000.0, 0.5 * nyquist), 80)
    if omega_guess:
        omegas = np.append(omegas, float(omega_guess))
    zetas = np.array([0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.85, 1.0, 1.3, 1.8, 2.5])
    if zeta_guess:
        zetas = np.append(zetas, float(zeta_guess))
    best = (math.inf, None)
    for w in omegas:
        for z in zetas:
            free, forced = _responses(tau, x0, w, z, dt)
            gg = float(forced @ forced)
            if gg <= 0.0:
                inv_k = 1.0 / float(k_guess)
            else:
                inv_k = float(forced @ (e - free)) / gg
            if inv_k <= 0.0:
                inv_k = 1.0 / float(k_guess)
            cost = float(np.sum((free + forced * inv_k - e) ** 2))
            if cost < best[0]:
                best = (cost, (w, z, 1.0 / inv_k))

    def residual(p):
        w, z, k = np.exp(p)
        free, forced = _responses(tau, x0, w, z, dt)
        return (free + forced / k - e) / scale

    start = np.log(np.array(best[1], float))
    sol = least_squares(residual, start, method='trf', x_scale=1.0, xtol=1e-12, ftol=1e-12,
                        gtol=1e-12, max_nfev=400)
    w, z, k = (float(v) for v in np.exp(sol.x))
    res = sol.fun * scale
    ss_tot = float(np.sum((e - np.mean(e)) ** 2))
    return {
        'omega_n': w, 'zeta': z, 'k': k, 'e0': x0[0], 'de0': x0[1],
        'rms_residual': float(np.sqrt(np.mean(res ** 2))),
        'r2': 1.0 - float(np.sum(res ** 2)) / ss_tot if ss_tot > 0 else float('nan'),
        'success': bool(sol.success), 'message': str(sol.message), 'nfev': int(sol.nfev),
    }


# --------------------------------------------------------------------------------------------
# Alignment helpers
# --------------------------------------------------------------------------------------------

def _align(ref_ns: np.ndarray, src_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (sampled at src_ns) at the stamps ref_ns: exact stamp matches, else linear
    interpolation inside the source range, NaN outside."""
    values = np.asarray(values, float)
    out = np.full((len(ref_ns),) + values.shape[1:], np.nan)
    if len(src_ns) == 0:
        return out
    idx = np.searchsorted(src_ns, ref_ns)
    idx_c = np.clip(idx, 0, len(src_ns) - 1)
    exact = src_ns[idx_c] == ref_ns
    out[exact] = values[idx_c[exact]]
    if not np.all(exact):
        rest = ~exact
        tr = ref_ns[rest].astype(float)
        ts = src_ns.astype(float)
        inside = (tr >= ts[0]) & (tr <= ts[-1])
        cols = values.reshape(len(src_ns), -1)
        interp = np.full((len(tr), cols.shape[1]), np.nan)
        for j in range(cols.shape[1]):
            interp[inside, j] = np.interp(tr[inside], ts, cols[:, j])
        out[rest] = interp.reshape((len(tr),) + values.shape[1:])
    return out


def generalized_torque(arrays: dict, at_ns: np.ndarray | None = None):
    """(stamps, generalized tau_e (N,3)) from the base-frame external_torque topic.

    theta for the conversion: sim/true_state at the same stamp, else platform_state.
    With at_ns, the result is aligned to those stamps.
    """
    from shoulder_kinematics.rotation import generalized_from_base_torque
    ext = arrays['external_torque']
    stamps = ext['stamp_ns']
    src = arrays.get('true_state') or arrays.get('platform_state')
    theta = _align(stamps, src['stamp_ns'], src['position']) if src is not None else \
        np.zeros((len(stamps), 3))
    theta = np.where(np.isfinite(theta), theta, 0.0)
    tau = np.array([generalized_from_base_torque(th, tb)
                    for th, tb in zip(theta, ext['torque_base'])]).reshape(-1, 3)
    if at_ns is None:
        return stamps, tau
    out = _align(at_ns, stamps, tau)
    return at_ns, out


# --------------------------------------------------------------------------------------------
# Analysis
# --------------------------------------------------------------------------------------------

def _tolerances(scenario) -> tuple[str, dict]:
    name = 'noisy' if scenario.noise_enabled else 'noise_free'
    return name, dict(TOLERANCES[name])


def _target(scenario):
    from shoulder_impedance.gains import design_gains, hz_to_rad_s
    wn = hz_to_rad_s(scenario.natural_frequency_hz)
    return wn, design_gains(wn, scenario.damping_ratio, scenario.desired_inertia)


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    kernel = np.ones(n) / n
    pad = n // 2
    xp = np.pad(x, (pad, n - 1 - pad), mode='edge')
    return np.convolve(xp, kernel, mode='valid')


def _check(checks, axis, quantity, value, target, error, limit, unit, passed):
    checks.append({'name': f'{axis}.{quantity}' if axis else quantity, 'axis': axis,
                   'quantity': quantity, 'value': value, 'target': target, 'error': error,
                   'limit': limit, 'unit': unit, 'passed': bool(passed)})


def _f(x):
    """JSON-friendly float (None for NaN / inf)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def analyse(arrays: dict, scenario) -> dict:
    """Figures of merit of one run (see the module docstring); the body of summary.json.

    arrays: `shoulder_sim.recording.topic_arrays` of the recording (platform_state,
    impedance_error and impedance_residual needed; external_torque needed with pulses).
    """
    for key in REQUIRED_TOPICS:
        if key not in arrays or len(arrays[key]['t']) == 0:
            raise InputError(f'the recording has no {key} messages')
    if scenario.pulses and 'external_torque' not in arrays:
        raise InputError('the scenario applies external torque but the recording has no '
                         'external_torque messages')
    tol_set, tol = _tolerances(scenario)
    wn_target, gains = _target(scenario)
    zeta_target = float(scenario.damping_ratio)
    kd = np.asarray(gains.stiffness)
    notes: list[str] = []

    err = arrays['impedance_error']
    t_ns = err['stamp_ns']
    t = err['t']
    e = err['vector']
    n = len(t)
    dt = float(np.median(np.diff(t))) if n > 1 else 1.0 / scenario.control_rate_hz
    if 'external_torque' in arrays:
        _, tau = generalized_torque(arrays, t_ns)
        missing = ~np.all(np.isfinite(tau), axis=1)
        if np.any(missing):
            notes.append(f'{int(missing.sum())} error samples without an external_torque '
                         f'sample around them: tau_e taken as 0 there')
            tau = np.where(np.isfinite(tau), tau, 0.0)
    else:
        tau = np.zeros((n, 3))
        notes.append('no external_torque topic recorded: tau_e = 0 assumed (no pulses)')

    checks: list[dict] = []
    axes: dict[str, dict] = {a: {} for a in AXES}
    windows: dict[str, Any] = {'free_motion': None, 'contact': None, 'steady': None,
                               'fit': None}

    # ---- free motion ----
    pulse = scenario.pulses[0] if scenario.pulses else None
    if len(scenario.pulses) > 1:
        notes.append(f'{len(scenario.pulses)} pulses: the contact figures of merit use the '
                     f'first one')
    free = t < pulse.start if pulse is not None else np.ones(n, bool)
    if np.any(free):
        windows['free_motion'] = [_f(t[free][0]), _f(t[free][-1])]
    for i, a in enumerate(AXES):
        if not np.any(free):
            axes[a]['free_motion'] = {'applicable': False, 'passed': None,
                                      'reason': 'no samples before the first pulse'}
            continue
        ef = e[free, i]
        rms, mx = float(np.sqrt(np.mean(ef ** 2))), float(np.max(np.abs(ef)))
        passed = mx <= tol['free_motion_max_abs_rad']
        axes[a]['free_motion'] = {'rms_error_rad': rms, 'max_abs_error_rad': mx,
                                  'limit_rad': tol['free_motion_max_abs_rad'],
                                  'passed': bool(passed)}
        _check(checks, a, 'free_motion_max_abs_error', mx, 0.0, mx,
               tol['free_motion_max_abs_rad'], 'rad', passed)

    # ---- contact window (first pulse) ----
    contact = {'applicable': pulse is not None}
    fits: dict[str, dict] = {}
    if pulse is None:
        contact['reason'] = 'the scenario has no external torque pulse (free motion only)'
        for a in AXES:
            for q in ('steady_error', 'overshoot', 'natural_frequency', 'damping_ratio'):
                axes[a][q] = {'applicable': False, 'reason': contact['reason'], 'passed': None}
    else:
        full_from = pulse.start + pulse.rise_time
        in_contact = (t >= pulse.start) & (t < pulse.end)
        steady_from = max(pulse.end - ANALYSIS['steady_window_s'], full_from)
        if steady_from > pulse.end - ANALYSIS['steady_window_s']:
            notes.append(f'pulse shorter than rise + {ANALYSIS["steady_window_s"]} s: steady '
                         f'window shortened to [{steady_from}, {pulse.end}) s')
        steady = (t >= steady_from) & (t < pulse.end)
        if not np.any(steady) or not np.any(in_contact):
            raise InputError(f'no impedance_error samples inside the contact window '
                             f'[{pulse.start}, {pulse.end}) s (recording ends at {t[-1]:.3f} s)')
        fit_from = pulse.start - ANALYSIS['fit_lead_s']
        fit_to = min(float(t[-1]), pulse.end + pulse.rise_time + ANALYSIS['fit_tail_s'])
        in_fit = (t >= fit_from) & (t <= fit_to)
        windows['contact'] = [pulse.start, pulse.end + pulse.rise_time]
        windows['steady'] = [steady_from, pulse.end]
        windows['fit'] = [_f(t[in_fit][0]), _f(t[in_fit][-1])]
        e_ss = e[steady].mean(axis=0)
        tau_bar = tau[steady].mean(axis=0)
        predicted = np.linalg.solve(kd, tau_bar)
        loaded = np.abs(tau_bar) > ANALYSIS['unloaded_axis_fraction'] * max(
            float(np.max(np.abs(tau_bar))), 1e-12)
        contact.update({'pulse': {'start': pulse.start, 'end': pulse.end,
                                  'rise_time': pulse.rise_time,
                                  'torque_nm': list(pulse.torque)},
                        'mean_torque_nm': [float(x) for x in tau_bar]})
        # overshoot prediction
        os_formula = predicted_overshoot(zeta_target)
        # the fit grid (uniform)
        tf, ef_all, tauf_all = t[in_fit], e[in_fit], tau[in_fit]
        try:
            _uniform_dt(tf)
        except ValueError:
            grid = np.arange(tf[0], tf[-1] + 0.5 * dt, dt)
            ef_all = np.column_stack([np.interp(grid, tf, ef_all[:, i]) for i in range(3)])
            tauf_all = np.column_stack([np.interp(grid, tf, tauf_all[:, i]) for i in range(3)])
            tf = grid
            notes.append('non-uniform stamps in the fit window: resampled on a uniform grid')
        smooth_n = 1
        if scenario.noise_enabled:
            smooth_n = max(1, int(round(1.0 / (50.0 * scenario.natural_frequency_hz) / dt)))
            if smooth_n > 1:
                notes.append(f'sensor noise: e smoothed by a centred {smooth_n}-sample moving '
                             f'average before taking the overshoot peak')
        for i, a in enumerate(AXES):
            if not loaded[i]:
                reason = 'axis not loaded by the pulse (mean torque ~ 0)'
                for q in ('steady_error', 'overshoot', 'natural_frequency', 'damping_ratio'):
                    axes[a][q] = {'applicable': False, 'reason': reason, 'passed': None}
                continue
            # steady error
            rel = abs(e_ss[i] - predicted[i]) / abs(predicted[i])
            passed = rel <= tol['steady_error_rel']
            axes[a]['steady_error'] = {
                'measured_rad': float(e_ss[i]), 'predicted_rad': float(predicted[i]),
                'mean_torque_nm': float(tau_bar[i]), 'relative_error': float(rel),
                'tolerance': tol['steady_error_rel'], 'passed': bool(passed)}
            _check(checks, a, 'steady_error', float(e_ss[i]), float(predicted[i]),
                   float(rel), tol['steady_error_rel'], 'rad', passed)
            # overshoot
            s = 1.0 if e_ss[i] >= 0.0 else -1.0
            ec = _moving_average(e[in_contact, i], smooth_n)
            peak = float(np.max(s * ec))
            overshoot = (peak - abs(e_ss[i])) / abs(e_ss[i])
            if pulse.rise_time > 0.0:
                model = simulate_second_order(tf, tauf_all[:, i], wn_target, zeta_target,
                                              kd[i, i], *_initial_state(
                                                  tf, ef_all[:, i],
                                                  ANALYSIS['initial_slope_window_s']))
                mc = model[(tf >= pulse.start) & (tf < pulse.end)]
                m_ss = abs(float(np.linalg.solve(kd, tau_bar)[i]))
                os_pred = (float(np.max(s * mc)) - m_ss) / m_ss
                basis = 'target model simulated with the recorded tau_e (smooth rise)'
            else:
                os_pred = os_formula
                basis = 'exp(-pi zeta / sqrt(1 - zeta^2)) (step)'
            # the band of overshoots that zeta within its tolerance implies
            z_tol = tol['damping_ratio_rel']
            r_lo = predicted_overshoot(zeta_target * (1.0 + z_tol)) / max(os_formula, 1e-300)
            r_hi = predicted_overshoot(min(zeta_target * (1.0 - z_tol), 0.999999)) / max(
                os_formula, 1e-300)
            band = (os_pred * r_lo, os_pred * r_hi) if os_formula > 1e-6 else (0.0, 0.0)
            if os_pred > 1e-6:
                os_err = abs(overshoot - os_pred) / os_pred
                passed = band[0] <= overshoot <= band[1]
                limit = (band[1] - band[0]) / 2.0 / os_pred
            else:
                os_err = abs(overshoot - os_pred)
                limit = predicted_overshoot(min(zeta_target * (1.0 - z_tol), 0.999999))
                passed = os_err <= limit
                basis += '; predicted ~0: absolute deviation compared'
            axes[a]['overshoot'] = {
                'measured': float(overshoot), 'predicted': float(os_pred),
                'peak_rad': float(s * peak), 'relative_error': float(os_err),
                'band': [float(band[0]), float(band[1])],
                'tolerance': f'inside the band zeta (1 -/+ {z_tol:g}) implies',
                'prediction': basis, 'passed': bool(passed)}
            _check(checks, a, 'overshoot', float(overshoot), float(os_pred),
                   float(os_err), float(limit), '1', passed)
            # fit
            # blind fit: the grid does not contain the target, which is only compared after
            fit = fit_second_order(tf, ef_all[:, i], tauf_all[:, i], k_guess=kd[i, i])
            fits[a] = fit
            w_err = abs(fit['omega_n'] - wn_target) / wn_target
            z_err = abs(fit['zeta'] - zeta_target) / zeta_target
            pw = w_err <= tol['natural_frequency_rel']
            pz = z_err <= tol['damping_ratio_rel']
            axes[a]['natural_frequency'] = {
                'fitted_rad_s': fit['omega_n'], 'fitted_hz': fit['omega_n'] / (2 * math.pi),
                'target_rad_s': wn_target, 'relative_error': float(w_err),
                'tolerance': tol['natural_frequency_rel'], 'passed': bool(pw)}
            axes[a]['damping_ratio'] = {
                'fitted': fit['zeta'], 'target': zeta_target, 'relative_error': float(z_err),
                'tolerance': tol['damping_ratio_rel'], 'passed': bool(pz)}
            axes[a]['fit'] = {
                'static_stiffness_nm_per_rad': fit['k'], 'target_stiffness_nm_per_rad':
                float(kd[i, i]), 'e0_rad': fit['e0'], 'de0_rad_s': fit['de0'],
                'rms_residual_rad': fit['rms_residual'], 'r2': _f(fit['r2']),
                'success': fit['success'], 'nfev': fit['nfev']}
            _check(checks, a, 'natural_frequency', fit['omega_n'], wn_target,
                   float(w_err), tol['natural_frequency_rel'], 'rad/s', pw)
            _check(checks, a, 'damping_ratio', fit['zeta'], zeta_target,
                   float(z_err), tol['damping_ratio_rel'], '1', pz)

    # ---- eq. 21 residual ----
    res = arrays['impedance_residual']['vector']
    tau_scale = float(np.max(np.abs(tau))) if tau.size else 0.0
    if tau_scale <= 1e-9:
        tau_scale = ANALYSIS['residual_scale_without_torque_nm']
        scale_basis = 'no external torque: 1 N m'
    else:
        scale_basis = 'largest |tau_e| (generalized, any axis)'
    limit = tol['residual_rms_frac'] * tau_scale
    for i, a in enumerate(AXES):
        rms = float(np.sqrt(np.mean(res[:, i] ** 2)))
        passed = rms <= limit
        axes[a]['residual'] = {'rms_nm': rms, 'max_abs_nm': float(np.max(np.abs(res[:, i]))),
                               'limit_nm': limit, 'scale_nm': tau_scale,
                               'scale_basis': scale_basis, 'passed': bool(passed)}
        _check(checks, a, 'residual_rms', rms, 0.0, rms, limit, 'N m', passed)

    not_applicable = [f'{a}.{q}' for a in AXES for q, v in axes[a].items()
                      if isinstance(v, dict) and v.get('applicable') is False]
    return {
        'scenario': {'name': scenario.name, 'file': scenario.source_file,
                     'noise_enabled': bool(scenario.noise_enabled),
                     'duration_s': scenario.duration, 'control_rate_hz': scenario.control_rate_hz,
                     'pulses': [{'start': p.start, 'end': p.end, 'torque_nm': list(p.torque),
                                 'rise_time': p.rise_time} for p in scenario.pulses]},
        'samples': int(n),
        'sim_duration_s': float(t[-1] - t[0]) if n > 1 else 0.0,
        't_start_s': float(t[0]), 't_end_s': float(t[-1]),
        'target': {'natural_frequency_hz': scenario.natural_frequency_hz,
                   'omega_n_rad_s': wn_target, 'damping_ratio': zeta_target,
                   'desired_inertia': [float(x) for x in np.diag(gains.inertia)],
                   'damping_diag': [float(x) for x in np.diag(gains.damping)],
                   'stiffness_diag': [float(x) for x in np.diag(kd)],
                   'stiffness_matrix': kd.tolist(),
                   'overshoot': predicted_overshoot(zeta_target)},
        'tolerance_set': tol_set,
        'tolerances': tol,
        'analysis_settings': dict(ANALYSIS),
        'windows': windows,
        'contact': contact,
        'axes': axes,
        'checks': checks,
        'not_applicable': not_applicable,
        'all_passed': bool(checks) and all(c['passed'] for c in checks),
        'notes': notes,
        '_fits': fits,   # removed before writing summary.json (used by the figures)
    }


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------

def _shade(ax, scenario, label=True):
    for j, p in enumerate(scenario.pulses):
        ax.axvspan(p.start, p.end + p.rise_time, color='tab:orange', alpha=0.15, lw=0,
                   label='contact (external torque)' if label and j == 0 else None)


def make_figures(arrays: dict, scenario, analysis: dict, out_dir: str) -> list[str]:
    """Write the four PNGs into out_dir; returns their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    err = arrays['impedance_error']
    t, e = err['t'], err['vector']
    ps = arrays['platform_state']
    theta_est = _align(err['stamp_ns'], ps['stamp_ns'], ps['position'])
    theta_d = theta_est + e
    ts = arrays.get('true_state')
    name = scenario.name
    paths = []

    def new(title):
        fig, axs = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True)
        fig.suptitle(f'{title}\nscenario {name}'
                     + (' (sensor noise)' if scenario.noise_enabled else ' (noise-free)'))
        return fig, axs

    def done(fig, axs, fname):
        axs[-1].set_xlabel('time [s]')
        for ax in axs:
            ax.grid(True, alpha=0.3)
            ax.legend(loc='best', fontsize=8)
        fig.tight_layout()
        path = os.path.join(out_dir, fname)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    # tracking
    fig, axs = new('Tracking: orientation theta and reference theta_d (seed Figs. 4, 6)')
    for i, (ax, a) in enumerate(zip(axs, AXES)):
        _shade(ax, scenario)
        ax.plot(t, theta_d[:, i], 'k--', lw=1.2, label=f'{a} desired (theta_d)')
        ax.plot(t, theta_est[:, i], color='tab:blue', lw=1.2, label=f'{a} estimated (FK)')
        if ts is not None:
            ax.plot(ts['t'], ts['position'][:, i], color='tab:red', lw=0.6,
                    label=f'{a} true (simulator)')
        ax.set_ylabel(f'{a} [rad]')
    done(fig, axs, 'tracking.png')

    # tracking error
    fig, axs = new('Tracking error e = theta_d - theta (seed Fig. 7)')
    fits = analysis.get('_fits', {})
    windows = analysis.get('windows', {})
    for i, (ax, a) in enumerate(zip(axs, AXES)):
        _shade(ax, scenario)
        ax.plot(t, 1e3 * e[:, i], color='tab:blue', lw=1.0, label=f'e {a}')
        fm = analysis['axes'][a].get('free_motion', {})
        if fm.get('limit_rad') and windows.get('free_motion'):
            lo, hi = windows['free_motion']
            lim = 1e3 * fm['limit_rad']
            ax.hlines([lim, -lim], lo, hi, colors='grey', linestyles=':', lw=1.0,
                      label='free-motion limit')
        se = analysis['axes'][a].get('steady_error', {})
        if se.get('predicted_rad') is not None and windows.get('steady'):
            lo, hi = windows['contact']
            ax.hlines(1e3 * se['predicted_rad'], lo, hi, colors='tab:green', linestyles='--',
                      lw=1.2, label='predicted steady error K_D^-1 tau_e')
        if a in fits and windows.get('fit'):
            f = fits[a]
            lo, hi = windows['fit']
            m = (t >= lo) & (t <= hi)
            try:
                tau_ax = generalized_torque(arrays, err['stamp_ns'][m])[1][:, i]
                tau_ax = np.where(np.isfinite(tau_ax), tau_ax, 0.0)
                model = simulate_second_order(t[m], tau_ax, f['omega_n'], f['zeta'], f['k'],
                                              f['e0'], f['de0'])
                ax.plot(t[m], 1e3 * model, color='tab:red', lw=0.9, ls='--',
                        label=f"fit: omega_n = {f['omega_n'] / (2 * math.pi):.3f} Hz, "
                              f"zeta = {f['zeta']:.3f}")
            except (ValueError, KeyError):
                pass
        ax.set_ylabel(f'e {a} [mrad]')
    done(fig, axs, 'tracking_error.png')

    # residual
    res = arrays['impedance_residual']
    fig, axs = new('Target-impedance residual M_D e\'\' + B_D e\' + K_D e - tau_e '
                   '(eq. 21; seed Figs. 5, 8)')
    for i, (ax, a) in enumerate(zip(axs, AXES)):
        _shade(ax, scenario)
        ax.plot(res['t'], res['vector'][:, i], color='tab:purple', lw=0.8,
                label=f'residual {a}')
        r = analysis['axes'][a].get('residual', {})
        if r.get('limit_nm') is not None:
            ax.axhline(r['limit_nm'], color='grey', ls=':', lw=1.0, label='RMS limit (+/-)')
            ax.axhline(-r['limit_nm'], color='grey', ls=':', lw=1.0)
        ax.set_ylabel(f'{a} [N m]')
    done(fig, axs, 'impedance_residual.png')

    # external torque
    fig, axs = new('External torque tau_e (generalized, conjugate to theta_dot)')
    if 'external_torque' in arrays:
        te, tau = generalized_torque(arrays)
        tt = te.astype(float) * 1e-9
        tb = arrays['external_torque']['torque_base']
    else:
        tt, tau, tb = t, np.zeros((len(t), 3)), None
    cmd = np.array([scenario.external_torque(x) for x in tt]).reshape(-1, 3)
    for i, (ax, a) in enumerate(zip(axs, AXES)):
        _shade(ax, scenario)
        ax.plot(tt, tau[:, i], color='tab:blue', lw=1.2,
                label=f'tau_e {a} (recorded, generalized)')
        if tb is not None:
            ax.plot(tt, tb[:, i], color='grey', lw=0.7, alpha=0.8,
                    label='recorded, base frame (topic)')
        ax.plot(tt, cmd[:, i], color='tab:orange', lw=1.0, ls='--', label='scenario')
        ax.set_ylabel(f'tau_e {a} [N m]')
    done(fig, axs, 'external_torque.png')
    return paths


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------

def load_inputs(directory: str, scenario_path: str | None = None):
    """(arrays, scenario, recording) of DIR; InputError naming what is missing."""
    from shoulder_sim.recording import RecordingError, read_recording, topic_arrays
    from shoulder_sim.scenario import ScenarioError, load_scenario, resolve_scenario_path

    if not os.path.isdir(directory):
        raise InputError(f'{directory}: no such directory')
    rec_path = os.path.join(directory, 'recording.mcap')
    if not os.path.isfile(rec_path):
        raise InputError(f'missing {rec_path} (the recorder\'s MCAP file)')
    scen_path = scenario_path or os.path.join(directory, 'scenario.yaml')
    if not os.path.isfile(scen_path):
        if scenario_path and os.sep not in scenario_path and \
                not scenario_path.endswith(('.yaml', '.yml')):
            try:                                # the name of an installed scenario
                scen_path = resolve_scenario_path(scenario_path)
            except ScenarioError as exc:
                raise InputError(str(exc)) from exc
        else:
            raise InputError(f'missing {scen_path} (the scenario of the run; give '
                             f'--scenario FILE)')
    try:
        scenario = load_scenario(scen_path)
    except ScenarioError as exc:
        raise InputError(f'bad scenario {scen_path}: {exc}') from exc
    try:
        recording = read_recording(rec_path, topics=TOPICS_READ)
    except RecordingError as exc:
        raise InputError(str(exc)) from exc
    arrays = topic_arrays(recording)
    required = list(REQUIRED_TOPICS) + (['external_torque'] if scenario.pulses else [])
    missing = []
    for key in required:
        if key not in arrays:
            topic = [t for t in recording if t.endswith('/' + key)]
            missing.append(f'{topic[0]} (no messages)' if topic else f'<ns>/{key} (not recorded)')
    if missing:
        raise InputError(f'{rec_path} lacks required topics: {", ".join(missing)}')
    return arrays, scenario, recording


def _fmt(x, unit=''):
    if x is None:
        return '-'
    if isinstance(x, float):
        return f'{x:.4g}'
    return str(x)


def print_table(summary: dict, out=None) -> None:
    """The PASS/FAIL table of summary['checks'] (and the n/a ones)."""
    out = sys.stdout if out is None else out
    rows = [('check', 'value', 'target', 'error', 'limit', 'unit', 'result')]
    for c in summary['checks']:
        rows.append((c['name'], _fmt(c['value']), _fmt(c['target']), _fmt(c['error']),
                     _fmt(c['limit']), c['unit'], 'PASS' if c['passed'] else 'FAIL'))
    for name in summary.get('not_applicable', []):
        rows.append((name, '-', '-', '-', '-', '', 'n/a'))
    widths = [max(len(r[j]) for r in rows) for j in range(len(rows[0]))]
    for k, r in enumerate(rows):
        print('  '.join(s.ljust(w) for s, w in zip(r, widths)).rstrip(), file=out)
        if k == 0:
            print('  '.join('-' * w for w in widths), file=out)
    print(f"overall: {'PASS' if summary['all_passed'] else 'FAIL'} "
          f"({sum(c['passed'] for c in summary['checks'])}/{len(summary['checks'])} passed, "
          f"tolerances: {summary['tolerance_set']})", file=out)


def run_report(directory: str, scenario_path: str | None = None) -> dict:
    """Analyse DIR, write figures and summary.json; returns the summary."""
    arrays, scenario, recording = load_inputs(directory, scenario_path)
    analysis = analyse(arrays, scenario)
    fig_dir = os.path.join(directory, 'figures')
    paths = make_figures(arrays, scenario, analysis, fig_dir)
    analysis.pop('_fits', None)
    summary = {'report_version': 1,
               'directory': os.path.abspath(directory),
               'recording': {'file': os.path.abspath(recording.path),
                             'truncated': bool(recording.truncated),
                             'message_counts': recording.counts()},
               **analysis,
               'figures': [os.path.relpath(p, directory) for p in paths]}
    if recording.truncated:
        summary['notes'].append('recording.mcap was not closed (no footer): read by recovery; '
                                'the last unflushed messages are missing')
    with open(os.path.join(directory, 'summary.json'), 'w', encoding='utf-8') as f:
        json.dump(summary, f, indent=2, allow_nan=False, default=_json_default)
        f.write('\n')
    return summary


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f'not JSON serializable: {type(o).__name__}')


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='report', description='Figures and figures of merit of one recorded scenario run '
        '(DIR/recording.mcap + DIR/scenario.yaml -> DIR/figures/*.png, DIR/summary.json).')
    parser.add_argument('directory', metavar='DIR', help='run directory')
    parser.add_argument('--scenario', metavar='FILE',
                        help='scenario file or installed scenario name '
                             '(default: DIR/scenario.yaml)')
    args = parser.parse_args(list(argv) if argv is not None else None)
    try:
        summary = run_report(args.directory, args.scenario)
    except InputError as exc:
        print(f'report: unusable input: {exc}', file=sys.stderr)
        return 2
    d = summary['directory']
    print(f'report: scenario {summary["scenario"]["name"]}, {summary["samples"]} samples, '
          f'{summary["sim_duration_s"]:.3f} s sim time')
    print(f'report: figures in {os.path.join(d, "figures")}: '
          + ', '.join(os.path.basename(p) for p in summary['figures']))
    print(f'report: summary in {os.path.join(d, "summary.json")}')
    for note in summary['notes']:
        print(f'report: note: {note}')
    print_table(summary)
    return 0 if summary['all_passed'] else 1


if __name__ == '__main__':
    sys.exit(main())
