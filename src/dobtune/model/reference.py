"""The proposed law tracking a reference car: the ``dobc-reference`` family (docs/design.md section 8).

y1 = Mb*xs + Mus*xw is the quarter car's flat output (u cancels from y1'' = -Kt*(xw - r)), so
any car one would rather ride in is a y1 reference. The law carries a reference car on the
observer's road estimate d_hat1 (which estimates r; the observer's lambda1 is its filter):

    x_R' = A_R x_R + E_R d_hat1

x_R = [xs, xs', xw, xw'] of the ``skyhook-groundhook`` car (its force u_R = -c_sky_ref*xs' -
c_gnd_ref*xw' between body and wheel, as that family defines it) with the design car's masses
and tire and its own spring k_ref and damper c_ref. A car with one actuator, so that
y1_R'' = -Kt*(xw_R - d_hat1): the real car can follow its y1 exactly (dampers to the inertial
frame would put their forces into y1_R'', and no car with one actuator has that y1). Its four
poles are poles of the loop: the reference car must be stable.
The recursion of section 3 runs on the augmented state [y; x_R] with

    z1 = y1 - y1_ref,   y1_ref = Mb*xs_R + Mus*xw_R

The augmentation is the levelling one generalised (levelling: one state r_lp, y1_ref =
(Mb+Mus)*r_lp): the states are driven by d_hat1, not by d, so their derivatives belong to the
known dynamics L and they have no row in E. :func:`levelling_states` is levelling in this form.

Driven by d_hat1 itself, y1_R'' holds Kt*d_hat1, which cancels the plant's Kt*d_hat1 in M: the
coupling of M with e1 no longer grows with lambda1 (docs/design.md section 8). A low-pass filter
between d_hat1 and the reference car (measured: 16-560x passive on ISO C) moves that term
to P, multiplied by the filter's corner.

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
#: defaults of c1..c4, lambda1, lambda2 (1/s), eps1, eps2: a computable design in scaled coordinates
#: that meets the theorem (lambda1/omega = 5.8 > 3*eps1), unlike the paper's eps = 0.001
RECURSION_DEFAULTS = (10.0, 10.0, 10.0, 10.0, 300.0, 300.0, 1.0, 1.0)
#: the reference parameters, in vector order
REFERENCE_NAMES = ("k_ref", "c_ref", "c_sky_ref", "c_gnd_ref")
#: dobc-reference-leaky's extra parameter (after the reference car's): the leak of its reference
LEAKY_NAMES = REFERENCE_NAMES + ("leak_ref",)


def reference_car_matrices(vehicle, k, c, sky, gnd):
    """(A_R, E_R) of the reference car, state [xs, xs', xw, xw'], input road height (numpy or
    CasADi): with f = -k*(xs-xw) - c*(xs'-xw') - sky*xs' - gnd*xw' (suspension + actuator force
    on the body), Mb*xs'' = f, Mus*xw'' = -f - Kt*(xw - r)."""
    Mb, Mus, Kt = vehicle.Mb, vehicle.Mus, vehicle.Kt
    f = [-k, -(c + sky), k, c - gnd]
    rows = [[0, 1, 0, 0], [v / Mb for v in f], [0, 0, 0, 1],
            [-f[0] / Mus, -f[1] / Mus, -(f[2] + Kt) / Mus, -f[3] / Mus]]
    return rows, [0, 0, 0, Kt / Mus]



def synthesize(design, y, dhat, theta):
    """``dobc-reference``: the recursion on [y; law states] tracking the reference car's y1."""
    return design._synthesize(y, dhat, theta)


def reference_states(vehicle):
    """The ``dobc-reference`` law states: the reference car on the road estimate d_hat1,
    [xs_R, xs_R', xw_R, xw_R'] (see the module)."""

    def dynamics(dhat, xc, theta):
        k, c, sky, gnd = (theta[FIRST + i] for i in range(4))
        A, E = reference_car_matrices(vehicle, k, c, sky, gnd)
        return ca.vertcat(*[sum(A[i][j] * xc[j] for j in range(4)) + E[i] * dhat[0] for i in range(4)])

    return LawStates(("xs_ref", "vs_ref", "xw_ref", "vw_ref"), dynamics,
                     lambda xc, theta: vehicle.Mb * xc[0] + vehicle.Mus * xc[2])


def leaky_reference_states(vehicle):
    """The ``dobc-reference-leaky`` law states: the reference car of :func:`reference_states` and
    its y1 through a leaky double integration, [xs_R, xs_R', xw_R, xw_R', q1, q2].

    The practical sensors give no y1: the implementation rebuilds it from the accelerometers,
    y2h' = y1'' - w*y2h, y1h' = y2h + w*(a - y1h) (w = ``sensors.leak_rad_s``; the anchor a is 0,
    or the road-relative y1 - (Mb+Mus)*r that the tire load implies, `typical`'s). Either way y1h
    is y1 above w and carries no absolute motion below it (a = 0: y1h = s^2/(s + w)^2 y1; the
    road anchor: y1h -> y1 - (Mb+Mus)*r). The plain reference law regulates y1h - y1_R, a
    measurement without the slow absolute motion against a reference with it, and corrects their
    difference with force: on `typical` this costs it more than sampling, delay and the actuator
    together (docs/road-law.md). This law passes its reference's y1 through the same double leak,
    q2' = y1_R'' - w*q2, q1' = q2 - w*q1 with y1_R'' = -Kt*(xw_R - d_hat1) (one actuator), so
    q1 = s^2/(s + w)^2 y1_R, and regulates y1 to q1: with the zero anchor y1h - q1 =
    s^2/(s + w)^2 (y1 - y1_R) exactly. w is the gain ``leak_ref``, tuned with the others (default
    the implementation's default leak). On exact sensors (the ideal loop, the full set) q1 forgets
    a constant road, so this law does not level there: it holds y1 near 0 on a raised road.
    """
    base = reference_states(vehicle)

    def dynamics(dhat, xc, theta):
        w = theta[FIRST + len(REFERENCE_NAMES)]
        y1dd = -vehicle.Kt * (xc[2] - dhat[0])
        return ca.vertcat(base.dynamics(dhat, xc[:4], theta), xc[5] - w * xc[4], y1dd - w * xc[5])

    return LawStates(base.names + ("y1_ref_leaky", "y1_ref_leaky_rate"), dynamics, lambda xc, theta: xc[4])
