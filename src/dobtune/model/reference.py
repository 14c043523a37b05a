"""The proposed law tracking a reference car: the ``dobc-reference`` family (docs/design.md section 8).

y1 = Mb*xs + Mus*xw is the quarter car's flat output (u cancels from y1'' = -Kt*(xw - r)), so
any car one would rather ride in is a y1 reference. The law's own states are

    r_f' = w_ref*(d_hat1 - r_f)                   the observer's road estimate, low-passed
    x_R' = A_R x_R + E_R r_f                      a reference car on the road r_f

with x_R = [xs, xs', xw, xw'] of a car with the design car's masses and tire, spring k_ref,
damper c_ref, and the skyhook / groundhook forces -c_sky_ref*xs' - c_gnd_ref*xw' between body
and wheel. The recursion of section 3 runs on the augmented state [y; r_f; x_R] with

    z1 = y1 - y1_ref,   y1_ref = Mb*xs_R + Mus*xw_R

The augmentation is the levelling one generalised (levelling: one state r_lp, y1_ref =
(Mb+Mus)*r_lp): the states are driven by d_hat1, not by d, so their derivatives belong to the
known dynamics L and they have no row in E. :func:`levelling_states` is levelling in this form.

May import the base layer and model.vehicle.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


@dataclass(frozen=True)
class LawStates:
    """The states a law carries beyond the observer, and the y1 reference they generate.

    Attributes
    ----------
    names : tuple of str
        One name per state (signal and export names).
    dynamics : callable
        ``dynamics(dhat, xc, theta) -> xc'`` (CasADi, physical time, xc in its own units):
        driven by the estimates d_hat only (known dynamics, no row in E).
    y1_ref : callable
        ``y1_ref(xc, theta) -> y1 reference``, kg m.
    exact_hold : callable or None
        ``exact_hold(T) -> (a, b)``: the exact discretisation xc+ = a*xc + b*d_hat1 for d_hat1
        held over a sample of T s, where it is gain-independent (levelling); None: the sampled
        controller uses the trapezoidal rule.
    """

    names: tuple
    dynamics: object
    y1_ref: object
    exact_hold: object = None

    @property
    def n(self):
        return len(self.names)


def levelling_states(vehicle, tau):
    """Levelling (docs/design.md section 7) as law states: r_lp' = (d_hat1 - r_lp)/tau,
    y1_ref = (Mb+Mus)*r_lp."""
    import math

    m = vehicle.Mb + vehicle.Mus
    return LawStates(("r_lp",), lambda dhat, xc, theta: (dhat[0] - xc[0]) / tau,
                     lambda xc, theta: m * xc[0],
                     lambda T: (math.exp(-T / tau), 1 - math.exp(-T / tau)))


#: index of the first reference parameter in the family's vector (after the recursion's 8)
FIRST = 8
#: the reference parameters, in vector order
REFERENCE_NAMES = ("k_ref", "c_ref", "c_sky_ref", "c_gnd_ref", "w_ref")


def reference_car_matrices(vehicle, k, c, sky, gnd):
    """(A_R, E_R) of the reference car, state [xs, xs', xw, xw'], input road height (numpy or
    CasADi): Mb*xs'' = -k*(xs-xw) - c*(xs'-xw') - sky*xs' - gnd*xw',
    Mus*xw'' = k*(xs-xw) + c*(xs'-xw') + sky*xs' + gnd*xw' - Kt*(xw - r)."""
    Mb, Mus, Kt = vehicle.Mb, vehicle.Mus, vehicle.Kt
    rows = [[0, 1, 0, 0],
            [-k / Mb, -(c + sky) / Mb, k / Mb, (c - gnd) / Mb],
            [0, 0, 0, 1],
            [k / Mus, (c + sky) / Mus, -(k + Kt) / Mus, -(c - gnd) / Mus]]
    return rows, [0, 0, 0, Kt / Mus]


def reference_states(vehicle):
    """The ``dobc-reference`` law states: [r_f, xs_R, xs_R', xw_R, xw_R'] (see the module)."""

    def dynamics(dhat, xc, theta):
        k, c, sky, gnd, w = (theta[FIRST + i] for i in range(5))
        A, E = reference_car_matrices(vehicle, k, c, sky, gnd)
        r_f, xR = xc[0], xc[1:5]
        car = [sum(A[i][j] * xR[j] for j in range(4)) + E[i] * r_f for i in range(4)]
        return ca.vertcat(w * (dhat[0] - r_f), *car)

    return LawStates(("r_f", "xs_ref", "vs_ref", "xw_ref", "vw_ref"), dynamics,
                     lambda xc, theta: vehicle.Mb * xc[1] + vehicle.Mus * xc[3])


def reference_parameters(Parameter):
    """The reference car's Parameter entries (``Parameter`` is the registry's class)."""
    return (
        Parameter("k_ref", "N/m", lambda v: v.Ka, lambda v: (0.05 * v.Ka, 5 * v.Ka),
                  "reference car's suspension spring"),
        Parameter("c_ref", "N s/m", lambda v: v.Ca, lambda v: (0.05 * v.Ca, 10 * v.Ca),
                  "reference car's suspension damper"),
        Parameter("c_sky_ref", "N s/m", 2000.0, (1.0, 3e4), "reference car's skyhook damper"),
        Parameter("c_gnd_ref", "N s/m", 100.0, (1.0, 1e4), "reference car's groundhook damper"),
        Parameter("w_ref", "rad/s", 300.0, (1.0, 1e4), "corner of the road-estimate filter"),
    )


def synthesize(design, y, dhat, theta):
    """``dobc-reference``: the recursion on [y; law states] tracking the reference car's y1."""
    return design._synthesize(y, dhat, theta)
