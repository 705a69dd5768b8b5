"""A robust term for the impedance law: a disturbance observer on the generalized momentum.

Why. The law of the seed paper (eqs. 19-20, shoulder_impedance.law) cancels the robot's
dynamics with its model M, V, G. With the plant's true M', V', G' and a friction f the closed
loop is no longer eq. 21: substituting eq. 19 into eq. 14,

    M' theta_ddot + V' + G' + f = u + V + G + tau_e,meas - tau_e,

so a wrong mass, centre of mass or inertia changes the apparent desired inertia (omega_n and
zeta move as sqrt(M / M')) and leaves a gravity error (G' - G) that offsets the steady error
from K_D^-1 tau_e. The paper ends by asking for a robust method for such uncertainty. Of the
candidates (adaptive gravity compensation, a sliding-mode term with a boundary layer, a
disturbance observer) the observer is chosen because (1) it needs no structure of the error
(mass, centre of mass, inertia, friction and actuator-side errors are all lumped torque),
(2) it adds no switching (no chatter against a stiff wall, unlike a sliding-mode term) and
(3) the library already has the observer this needs (shoulder_kinematics.momentum_observer,
De Luca and Mattone 2005), which uses no acceleration.

What it estimates. The momentum observer, run with the *nominal* model on the measured motion
and the applied generalized torque tau = (dl/dtheta)^T F_meas (eq. 15, the Hall-effect
forces), returns a first-order low-pass (bandwidth K_O) of everything that eq. 14 with the
nominal model does not explain:

    r = tau - M theta_ddot - V - G = tau_e + delta,
    delta = (M' - M) theta_ddot + (V' - V) + (G' - G) + f          (the model error).

How it separates model error from contact. The external torque the impedance must respond to
is tau_e; the observer alone cannot tell tau_e from delta.
  * measured tau_e (the external_torque topic, the default source): the measured torque is
    given to the observer as a known input, tau - tau_e,meas in place of tau, so that its
    output is delta_hat = LowPass_K_O(delta) directly. The contact torque is subtracted, not
    learnt: the term does not hide it, and eq. 19's tau_e and eq. 20's -tau_e act as in the
    paper. (Subtracting tau_e,meas from the observer's output instead, r - tau_e,meas, would
    leave the high-pass tau_e - LowPass(tau_e) at every contact and release: a transient
    that the exact model does not have.) Assumed: tau_e,meas is the torque the platform
    exerts (a torque-sensor error becomes model error and is compensated as such).
  * no measurement (`update(..., tau_e_measured=None)`): delta_hat is learnt only in free
    motion, as a slower first-order follower of r (time constant `learn_time`), and frozen
    during contact. Contact is declared when r departs from delta_hat by more than
    `contact_threshold` (N m, any axis) and ends when it comes back within half of it
    (hysteresis). Assumed: the model error changes slowly compared with a contact onset
    (gravity and mass errors vary with the pose, which moves slowly during contact; the fast
    inertial part (M' - M) theta_ddot is then not compensated), and contacts are larger than
    the threshold; a contact that builds up more slowly than learn_time is partly learnt as
    model error, i.e. hidden. This mode is for a machine without a torque sensor; the
    controller node uses the measured source.

How it enters the law (eq. 19 with the compensation):

    tau = u + V + G + tau_e,meas + delta_hat,                        (19')

and then, with delta_hat = delta, eq. 14 gives M theta_ddot = u, i.e. eq. 21 with the
nominal M again: M_D e_ddot + B_D e_dot + K_D e = tau_e. delta_hat is the observer's output of
the same sample (the torque estimate is algebraic: it uses this sample's measured forces, which
answer the previous command), so the term lags delta by the observer (first order, K_O) and
one sample. Filters (all optional, `torque_filter_hz`, `output_filter_hz`, `average_two`): the
observer's output carries the noise of p = M theta_dot (the velocity estimate) times K_O
(about 2.5 N m at 50 Hz with the default sensor noise); the force-lag compensation
(shoulder_impedance.distribution) multiplies a command's sample-to-sample change by
1 / (1 - exp(-dt / T_f)) = 3.7, and the loop then alternates sign every sample (commands at
the force limits at start, measured in the closed loop). The controller uses `average_two`,
the mean of the last two estimates: a zero at the Nyquist frequency that removes that
alternation for half a sample of delay (fitted omega_n and zeta unchanged, command chatter
2.5 x smaller); a first-order output filter at 15-40 Hz removes more noise but its lag lowers
zeta by 8-27 % on theta_y (measured), which is what the term is there to restore.
Its magnitude is clipped at `limit` per axis (N m): a sensor fault must not become
an unbounded torque.

With an exact model delta = 0 and delta_hat is the observer's noise only (tested: the fitted
omega_n, zeta and the steady error do not change beyond that noise).
"""
from __future__ import annotations

import numpy as np

from shoulder_kinematics.momentum_observer import MomentumObserver

ROBUST_TERMS = ('none', 'momentum_dob')


class MomentumDisturbanceObserver:
    """delta_hat, the model error torque of the nominal model [N m], generalized."""

    def __init__(self, dynamics, gain: float, *, limit: float = 50.0,
                 contact_threshold: float = 2.0, learn_time: float = 0.2,
                 torque_filter_hz: float = 0.0, output_filter_hz: float = 0.0,
                 average_two: bool = False):
        if not np.isfinite(limit) or limit <= 0.0:
            raise ValueError(f'robust term limit must be positive [N m], got {limit!r}')
        if not np.isfinite(contact_threshold) or contact_threshold <= 0.0:
            raise ValueError(f'contact_threshold must be positive [N m], got '
                             f'{contact_threshold!r}')
        if not np.isfinite(learn_time) or learn_time <= 0.0:
            raise ValueError(f'learn_time must be positive [s], got {learn_time!r}')
        self.learn_time = float(learn_time)
        self.average_two = bool(average_two)
        for name, v in (('torque_filter_hz', torque_filter_hz),
                        ('output_filter_hz', output_filter_hz)):
            if not np.isfinite(v) or v < 0.0:
                raise ValueError(f'{name} must be >= 0 [Hz], got {v!r}')
        self.torque_filter_w = 2.0 * np.pi * float(torque_filter_hz)
        self.output_filter_w = 2.0 * np.pi * float(output_filter_hz)
        self._tau_f = None
        self._out_f = None
        self._prev = None
        self.dynamics = dynamics
        self.observer = MomentumObserver(dynamics, gain)
        self.limit = float(limit)
        self.contact_threshold = float(contact_threshold)
        self.estimate = np.zeros(3)          # delta_hat
        self.total = np.zeros(3)             # r = tau_e + delta (the observer's output)
        self.in_contact = False              # without measurement: delta_hat frozen
        self.clipped = False

    @property
    def gain(self) -> np.ndarray:
        return self.observer.gain

    def reset(self) -> None:
        self.observer.reset()
        self.estimate = np.zeros(3)
        self.total = np.zeros(3)
        self.in_contact = False
        self.clipped = False
        self._tau_f = None
        self._out_f = None
        self._prev = None

    @staticmethod
    def _low_pass(state, x, w, dt):
        """First-order low-pass, exact for a held input over dt; None state: start at x."""
        if state is None or not dt > 0.0:
            return np.array(x, float)
        a = np.exp(-w * dt)
        return a * state + (1.0 - a) * x

    def update(self, dt: float, theta, theta_dot, measured_forces, tau_e_measured=None
               ) -> np.ndarray:
        """One sample: the applied torque from the measured actuator forces [N]; tau_e_measured
        the generalized external torque [N m] (None: learn in free motion, freeze in contact).
        Returns delta_hat [N m]."""
        tau = self.dynamics.actuator_torque(theta, measured_forces)       # eq. 15
        if self.torque_filter_w > 0.0:
            self._tau_f = self._low_pass(self._tau_f, tau, self.torque_filter_w, dt)
            tau = self._tau_f
        if tau_e_measured is not None:
            # the measured contact is a known input: the output is the model error alone
            delta = self.observer.update(dt, theta, theta_dot,
                                         tau - np.asarray(tau_e_measured, float))
            self.total = delta + np.asarray(tau_e_measured, float)
        else:
            r = self.observer.update(dt, theta, theta_dot, tau)
            self.total = r
            dev = float(np.max(np.abs(r - self.estimate)))
            if self.in_contact:
                self.in_contact = dev > 0.5 * self.contact_threshold
            else:
                self.in_contact = dev > self.contact_threshold
            if self.in_contact or not self.observer.started or not dt > 0.0:
                delta = self.estimate
            else:
                a = dt / (self.learn_time + dt)          # backward-Euler first-order follower
                delta = self.estimate + a * (r - self.estimate)
        if self.output_filter_w > 0.0:
            self._out_f = self._low_pass(self._out_f, delta, self.output_filter_w, dt)
            delta = self._out_f
        if self.average_two:
            prev = self._prev if self._prev is not None else delta
            self._prev = np.array(delta, float)
            delta = 0.5 * (delta + prev)
        clipped = np.clip(delta, -self.limit, self.limit)
        self.clipped = bool(np.any(clipped != delta))
        self.estimate = clipped
        return clipped.copy()
