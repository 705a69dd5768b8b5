"""The impedance controller's live settings, ROS-free: validate a change as a whole.

The node's live parameters (settable on the running controller with the standard parameter
services) are the gains (GAIN_PARAMETERS), the ramp time of a gain change, the residual
filter's cutoff and the input timeout. `LiveSettings.propose(changes)` merges a change into
the values in force and checks the result as a whole: the target impedance it defines
(controller.target_from_parameters: symmetric positive definite matrices) within the bounds
of gains.validate_target at the control rate (stable sampled loop: omega_n dt <= 0.1,
eig(M_D^-1 B_D) dt <= 0.2; damping ratio of every mode in [0.1, 5]; robot inertia at most 10
times M_D), and each other value within its range. It raises GainError with the reason (the
values in force stay) or returns the Proposal to apply.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from shoulder_impedance.gains import GainError, TargetImpedance

GAIN_PARAMETERS = ('natural_frequency_hz', 'damping_ratio', 'desired_inertia',
                   'inertia_matrix', 'damping_matrix', 'stiffness_matrix')
# name -> (min, max) of the other live values; residual_filter_hz: at most half the rate
OTHER_RANGES = {'gain_ramp_time': (0.01, 10.0), 'input_timeout': (0.0, 60.0),
                'residual_filter_hz': (0.0, None)}
LIVE_PARAMETERS = GAIN_PARAMETERS + tuple(OTHER_RANGES)


def _numbers(name: str, v, lengths) -> list[float]:
    """One number or a sequence of numbers (rclpy gives double arrays as array('d'))."""
    vals = [v] if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    try:
        vals = list(vals)
    except TypeError:
        raise GainError(f'{name}: expected numbers, got {v!r}') from None
    if isinstance(v, str) or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                 for x in vals):
        raise GainError(f'{name}: expected numbers, got {v!r}')
    vals = [float(x) for x in vals]
    if len(vals) not in lengths:
        raise GainError(f'{name}: expected {" or ".join(map(str, lengths))} values, got '
                        f'{len(vals)}: {vals}')
    if not all(math.isfinite(x) for x in vals):
        raise GainError(f'{name}: values must be finite, got {vals}')
    return vals


LENGTHS = {'natural_frequency_hz': (1, 3), 'damping_ratio': (1, 3), 'desired_inertia': (1, 3),
           'inertia_matrix': (0, 1, 9), 'damping_matrix': (0, 1, 9),
           'stiffness_matrix': (0, 1, 3, 9)}


def normalise(name: str, v):
    """A live parameter's value as the controller uses it (lists of floats, or a float)."""
    if name in LENGTHS:
        return _numbers(name, v, LENGTHS[name])
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise GainError(f'{name}: expected a finite number, got {v!r}')
    return float(v)


@dataclass(frozen=True)
class Proposal:
    values: dict                       # every live value after the change
    changed: tuple[str, ...]           # the names whose value changes
    target: TargetImpedance | None     # the new target if a gain changed, else None

    def describe(self) -> str:
        return ', '.join(f'{k} = {self.values[k]}' for k in self.changed) or 'no change'


class LiveSettings:
    def __init__(self, values: dict, rate_hz: float, check_target):
        """values: every live parameter's value; check_target(target) raises GainError if the
        target breaks the bounds (ImpedanceController.gain_limits_check at rate_hz)."""
        self.rate_hz = float(rate_hz)
        self.check_target = check_target
        self.values = {}
        first = self.propose({k: values[k] for k in LIVE_PARAMETERS}, initial=True)
        self.values = first.values
        self.target = first.target

    def _target(self, v: dict) -> TargetImpedance:
        from shoulder_impedance.controller import target_from_parameters
        target = target_from_parameters(v['natural_frequency_hz'], v['damping_ratio'],
                                        v['desired_inertia'], v['inertia_matrix'],
                                        v['damping_matrix'], v['stiffness_matrix'])
        self.check_target(target)
        return target

    def unused(self, v: dict) -> list[str]:
        """The gain parameters the setting `v` does not use (see target_from_parameters)."""
        from shoulder_impedance.controller import given_matrix
        if given_matrix(v['inertia_matrix']) or given_matrix(v['damping_matrix']):
            return ['natural_frequency_hz', 'damping_ratio', 'desired_inertia']
        if given_matrix(v['stiffness_matrix']):
            return ['natural_frequency_hz']
        return []

    def propose(self, changes: dict, *, initial: bool = False) -> Proposal:
        """The values after `changes` (name -> value, live names only), validated as a whole."""
        unknown = sorted(set(changes) - set(LIVE_PARAMETERS))
        if unknown:
            raise GainError(f'not live parameters: {unknown}')
        new = dict(self.values)
        for name, v in changes.items():
            new[name] = normalise(name, v)
        for name in ('gain_ramp_time', 'input_timeout', 'residual_filter_hz'):
            lo, hi = OTHER_RANGES[name]
            hi = self.rate_hz / 2.0 if hi is None else hi
            if not lo <= new[name] <= hi:
                raise GainError(f'{name} = {new[name]:g} outside [{lo:g}, {hi:g}]'
                                + (' (half the control rate)' if name == 'residual_filter_hz'
                                   else ''))
        changed = tuple(k for k in LIVE_PARAMETERS
                        if initial or k not in self.values or self.values[k] != new[k])
        target = None
        if initial or any(k in GAIN_PARAMETERS for k in changed):
            if not initial:
                ignored = [k for k in self.unused(new) if k in changes]
                if ignored:
                    raise GainError(
                        f'{", ".join(ignored)} not used by the gains in force (matrices given); '
                        f'set inertia_matrix, damping_matrix, stiffness_matrix to [0.0] in the '
                        f'same request (set_parameters_atomically) to design from them')
            target = self._target(new)
        return Proposal(new, changed, target)

    def accept(self, proposal: Proposal):
        self.values = dict(proposal.values)
        if proposal.target is not None:
            self.target = proposal.target
