"""Controllers from one synthesis recursion (docs/design.md section 3), by CasADi automatic differentiation.

Nothing here types eqs. (20)-(23) or (33) of the paper: every law is the recursion

    z1 = y1
    z2 = c1*z1 + L(z1)
    M  = z1 + (c2 + c_hat(z2))*z2 + L(z2)
    P  = z2 + (c3 + c_hat(M))*M + L(M)
    u  solves (c4 + c_hat(P))*P + M + L(P) = 0

where L is the derivative along the known dynamics (d replaced by d_hat, d_hat held constant)
and c_hat(z) = sum_j k_j(z)^2/(4*eps_j), k_j(z) = dz/dy*E_j + dz/d(d_hat_j)*lambda_j, the
auxiliary Young's-inequality gain of the paper. The conventional backstepping-like law (33) is
the same recursion with d_hat = 0 and c_hat = 0.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import replace

import casadi as ca
import numpy as np

from dobtune import GAIN_NAMES
from dobtune.errors import InputError
from dobtune.model import baselines as b
# the registry's types live in model/family.py (baselines builds its families from them); they
# are re-exported here, where every caller has always found them
from dobtune.model.family import ControllerFamily, FamilyGains, Gains, Parameter  # noqa: F401
from dobtune.model.parameters import LEAK_REF, RECURSION_PARAMETERS, REFERENCE_PARAMETERS
from dobtune.model.reference import levelling_states

def _recursion(design, y, dhat, theta):
    return design._synthesize(y, dhat, theta)


def _registry():
    from dobtune.model import reference as ref

    passive, baselines = b.family_registry()
    recursion = dict(parameters=RECURSION_PARAMETERS, synthesize=_recursion, recursion=True)
    families = [
        ControllerFamily("passive", tuple(p.name for p in passive), True, "physical", "physical",
                         "the passive car: u = 0 without gains; tuned, a spring and damper "
                         "(u = -(Ka'-Ka)*travel - (Ca'-Ca)*travel')",
                         synthesize=b.passive, parameters=passive, zero_without_gains=True),
        ControllerFamily("backstepping", GAIN_NAMES[:4], True, "physical", "physical",
                         "the conventional backstepping-like law, paper eq. (33)",
                         unused=(("lambda1", 1.0), ("lambda2", 1.0), ("eps1", math.inf), ("eps2", math.inf)),
                         **recursion),
        ControllerFamily("dobc", GAIN_NAMES, True, "scaled", "physical",
                         "the proposed disturbance-observer-based law, paper eq. (23)",
                         uses_observer=True, **recursion),
    ]
    families.append(ControllerFamily(
        "dobc-reference", GAIN_NAMES + ref.REFERENCE_NAMES, True, "scaled", "scaled",
        "the proposed law tracking the y1 of a reference car on the observer's road estimate",
        uses_observer=True, synthesize=ref.synthesize, law_states=ref.reference_states,
        parameters=tuple(replace(p, default=v) for p, v in zip(RECURSION_PARAMETERS, ref.RECURSION_DEFAULTS))
        + REFERENCE_PARAMETERS))
    families.append(replace(
        families[-1], name="dobc-reference-leaky", gains=GAIN_NAMES + ref.LEAKY_NAMES,
        doc="dobc-reference for the practical sensors: its reference's y1 through the same leaky "
            "double integration as the car's reconstructed y1", law_states=ref.leaky_reference_states,
        parameters=families[-1].parameters + (LEAK_REF,)))
    families += baselines
    return {f.name: f for f in families}


#: The controller registry: every family the tool knows, by name. Adding a family is one module
#: (its law) and one entry here (see docs/architecture.md).
CONTROLLERS = _registry()
#: names of the families that can be tuned
TUNABLE = tuple(n for n, f in CONTROLLERS.items() if f.tunable)
COORDINATES = ("physical", "scaled")
#: every parameter name of every family (what study files may name)
PARAMETER_NAMES = tuple(dict.fromkeys(n for f in CONTROLLERS.values() for n in f.names))


def check_levelling(levelling, controller):
    """The levelling time constant (s) as a float, or None; InputError naming ``levelling``."""
    if levelling is None:
        return None
    if isinstance(levelling, bool) or not isinstance(levelling, numbers.Real) or not math.isfinite(levelling) \
            or levelling <= 0:
        raise InputError(key="levelling", expected="a positive time constant in s (or off)", found=repr(levelling))
    if not CONTROLLERS[controller].uses_observer:
        raise InputError(key="levelling", expected="a controller with the disturbance observer (dobc): "
                         "levelling low-passes its road estimate d_hat1", found=f"controller {controller!r}")
    return float(levelling)


class Coordinates:
    """Where a law is derived: state y = S^-1 * Y, time t = tau/omega (docs/design.md section 4).

    ``physical``: S = I, omega = 1 (SI units as printed in the paper).
    ``scaled``: omega = sqrt(Kt*Mb/(Mus*(Mb+Mus))) unless given, and
    Y = diag(omega^2/Kt, omega/Kt, b2/Kt, b2/(Kt*omega)) * y, so that E_1 = [0, 1, 0, 0] and
    E_2 = [0, 0, 0, -1] and every coefficient but the force's is of order one.
    """

    def __init__(self, vehicle, kind="physical", omega=None):
        if kind not in COORDINATES:
            raise InputError(key="coordinates", expected=" | ".join(COORDINATES), found=repr(kind))
        self.kind = kind
        if kind == "physical":
            if omega is not None:
                raise InputError(key="omega", expected="no omega with physical coordinates",
                                 found=repr(omega))
            self.omega = 1.0
            self.S = np.eye(4)
        else:
            w = vehicle.omega if omega is None else omega
            if isinstance(w, bool) or not isinstance(w, numbers.Real) or not math.isfinite(w) or w <= 0:
                raise InputError(key="omega", expected="a positive number in rad/s", found=repr(w))
            self.omega = float(w)
            kt, b2 = vehicle.Kt, vehicle.b2
            self.S = np.diag([w**2 / kt, w / kt, b2 / kt, b2 / (kt * w)])
        A, B, E = vehicle.matrices()
        Si = np.linalg.inv(self.S)
        self.A = self.S @ A @ Si / self.omega
        self.B = self.S @ B / self.omega
        self.E = self.S @ E / self.omega


class Design:
    """A controller derived by the recursion: the law u(y, d_hat; gains) and what the proof needs.

    Attributes
    ----------
    controller : str
        A family of :data:`CONTROLLERS`.
    coordinates : Coordinates
        Where the law was derived.
    uses_observer : bool
        Whether u depends on d_hat (dobc only).
    parametrised : bool
        For a family with ``zero_without_gains`` (passive): derive its law in the gains (tuned,
        or gains given) instead of u = 0.
    young_counts : tuple of int or None
        n_j, how many Young's inequalities the recursion spends on channel j; the theorem's
        conditions are lambda_j > n_j*eps_j (scaled: lambda_j/omega > n_j*eps_j).
    levelling : float or None
        Time constant tau, s, of the levelling filter (docs/design.md section 7), or None (off).
    nc : int
        Number of controller states the loop carries for the law (1 with levelling: r_lp, m).
    law : casadi.Function
        (y[4], d_hat[2], gains[n_gains]) -> u, N; y in physical units, gains the loop vector
        (:meth:`loop_vector`; for the recursion the 8 gains as in :class:`Gains`).
        With levelling: (y[4], d_hat[2], gains[n_gains], r_lp[1]) -> u (:meth:`force` calls either).
    controller_dynamics : casadi.Function or None
        With levelling: (d_hat[2], r_lp[1]) -> r_lp' = (d_hat1 - r_lp)/tau, m/s.
    aux : casadi.Function
        gains[n_gains] -> auxiliary gains [c_hat(z2), c_hat(M), c_hat(P)] in design coordinates.
    """

    def __init__(self, vehicle, controller="dobc", coordinates="physical", omega=None, parametrised=False,
                 levelling=None):
        if controller not in CONTROLLERS:
            raise InputError(key="controller", expected=" | ".join(CONTROLLERS), found=repr(controller))
        self.vehicle, self.controller = vehicle, controller
        family = self.family = CONTROLLERS[controller]
        if family.law_states is not None and not family.recursion:
            # a family outside the recursion's options (dobc-reference) is derived in its own
            # coordinates, as --coordinates is the recursion's option
            coordinates, omega = family.fixed_coordinates, None if family.fixed_coordinates == "physical" else omega
        self.coordinates = Coordinates(vehicle, coordinates, omega)
        self.uses_observer = family.uses_observer
        self.levelling = check_levelling(levelling, controller)
        if self.levelling is not None and family.law_states is not None:
            raise InputError(key="levelling", expected=f"no levelling with {controller} (its reference "
                             "car already rests on the road estimate)", found=repr(levelling))
        #: the law's own states and the y1 reference they generate (None: y1_ref = 0)
        self.law_states = (levelling_states(vehicle, self.levelling) if self.levelling is not None
                           else family.law_states(vehicle) if family.law_states is not None else None)
        self.nc = 0 if self.law_states is None else self.law_states.n
        #: length of the parameter vector and of the vector the law and the loop take
        self.n_params = len(family.parameters)
        self.n_gains = family.loop_size or self.n_params
        y = ca.SX.sym("y", 4)
        dhat = ca.SX.sym("dhat", 2)
        theta = ca.SX.sym("gains", self.n_gains)
        #: the law's own states (r_lp with levelling), read by _synthesize
        self._xc = xc = ca.SX.sym("r_lp" if self.levelling is not None else "xc", self.nc)
        if family.synthesize is None or (family.zero_without_gains and not parametrised):
            u, aux, counts = ca.SX(0), ca.SX.zeros(3), None
        else:
            u, aux, counts = family.synthesize(self, y, dhat, theta)
        self.young_counts = counts
        self.parametrised = bool(parametrised) or not family.zero_without_gains
        self.aux = ca.Function("aux", [theta], [aux], ["gains"], ["aux"])
        if self.nc:
            xname = "r_lp" if self.levelling is not None else "xc"
            self.law = ca.Function("law", [y, dhat, theta, xc], [u], ["y", "dhat", "gains", xname], ["u"])
            self.controller_dynamics = ca.Function(
                "law_states", [dhat, xc, theta], [self.law_states.dynamics(dhat, xc, theta)],
                ["dhat", xname, "gains"], [xname + "_dot"])
        else:
            self.law = ca.Function("law", [y, dhat, theta], [u], ["y", "dhat", "gains"], ["u"])
            self.controller_dynamics = None
        # The plant is linear, so the law is u = K(gains) @ [y; d_hat] (with levelling [y; d_hat; r_lp]).
        self.feedback = ca.Function("feedback", [theta], [ca.jacobian(u, ca.vertcat(y, dhat, xc))],
                                    ["gains"], ["K"])
        #: parameter vector -> loop vector (identity but for families with ``to_loop``), MX
        self.to_loop = family.to_loop(self) if family.to_loop is not None else None

    def vector(self, gains=None):
        """The family's full parameter vector (numpy) of a gains object.

        Recursion families take :class:`Gains` (None: the paper's). The other families take
        :class:`FamilyGains` of their own, whose missing values are the family's defaults for
        the design's car; None or a :class:`Gains` (whose c/lambda/epsilon they do not use, as
        the passive car never did) gives the defaults (the passive car: u = 0).
        """
        family = self.family
        if family.recursion:
            if isinstance(gains, FamilyGains):
                raise InputError(f"{self.controller} takes c, lambda and epsilon, not "
                                 + ", ".join(gains.as_dict()), key="gains")
            return (gains or Gains()).vector()
        values = family.defaults(self.vehicle)
        if isinstance(gains, FamilyGains) and gains.values and not self.parametrised:
            raise ValueError(f"a {self.controller} design built without gains (u = 0) cannot take "
                             "gains: build it with parametrised=True")
        if isinstance(gains, FamilyGains):
            if gains.controller != self.controller:
                raise InputError(key="gains", expected=f"gains of {self.controller}",
                                 found=f"gains of {gains.controller}")
            values.update(gains.as_dict())
        return np.array([values[n] for n in family.names], dtype=float)

    def loop_vector(self, gains=None):
        """The vector the law and the closed loop take (numpy): :meth:`vector`, mapped by the
        family's ``to_loop`` where it has one."""
        v = self.vector(gains)
        if self.to_loop is None:
            return v
        return np.array(self.to_loop(v), dtype=float).ravel()

    def loop_parameters(self, theta):
        """The loop vector as a CasADi expression of the parameter vector ``theta``."""
        return theta if self.to_loop is None else self.to_loop(theta)

    def gains_dict(self, gains):
        """The JSON ``gains`` object: c/lambda/epsilon (None where unused) and, for the families
        outside the recursion, their parameters by name."""
        used = self.family.gain_groups()
        base = Gains().as_dict() if not isinstance(gains, Gains) else gains.as_dict()
        out = {k: [v if v != float("inf") else "inf" for v in vals] if used[k] else None
               for k, vals in base.items()}
        if not self.family.recursion and (isinstance(gains, FamilyGains) or self.controller != "passive"):
            # the untuned passive car (no gains given) keeps its three null fields only
            out.update(zip(self.family.names, map(float, self.vector(gains))))
        return out

    def force(self, y, dhat, theta, xc=None):
        """The law's force u(y, d_hat, gains[, r_lp]), whatever the design's controller states."""
        return self.law(y, dhat, theta, xc) if self.nc else self.law(y, dhat, theta)

    def _synthesize(self, y, dhat, theta):
        co = self.coordinates
        w = co.omega
        # The recursion runs in design coordinates X = S y with time tau = omega*t.
        X = ca.SX.sym("X", 4)
        u = ca.SX.sym("u")
        c = [theta[i] / w for i in range(4)]
        lam = [theta[4] / w, theta[5] / w]
        inv4eps = [1.0 / (4 * theta[6]), 1.0 / (4 * theta[7])]
        obs = self.uses_observer
        dh = dhat if obs else ca.SX.zeros(2)
        A, B, E = (ca.DM(m) for m in (co.A, co.B, co.E))
        xdot = ca.mtimes(A, X) + B * u + ca.mtimes(E, dh)
        counts = [0, 0]
        z1, Xy = X[0], X
        if self.nc:
            # Law states (levelling, docs/design.md section 7; a reference car, section 8): the
            # recursion runs on the augmented state [X; xc], xc (physical units) with known
            # dynamics (driven by d_hat, not by d: no row in E; design time tau = omega*t), and
            # regulates y1 to the reference y1_ref(xc) they generate.
            xc, ls = self._xc, self.law_states
            X = ca.vertcat(X, xc)
            xdot = ca.vertcat(xdot, ls.dynamics(dh, xc, theta) / w)
            E = ca.vertcat(E, ca.DM.zeros(self.nc, 2))
            z1 = z1 - float(co.S[0, 0]) * ls.y1_ref(xc, theta)

        def L(z):
            return ca.jtimes(z, X, xdot)

        def c_hat(z):
            if not obs:
                return 0
            total = 0
            for j in range(2):
                k = ca.mtimes(ca.jacobian(z, X), E[:, j]) + ca.jacobian(z, dhat[j]) * lam[j]
                if k.is_zero():
                    continue
                counts[j] += 1
                total = total + k**2 * inv4eps[j]
            return total

        z2 = c[0] * z1 + L(z1)
        ch2 = c_hat(z2)
        M = z1 + (c[1] + ch2) * z2 + L(z2)
        ch3 = c_hat(M)
        P = z2 + (c[2] + ch3) * M + L(M)
        ch4 = c_hat(P)
        residual = (c[3] + ch4) * P + M + L(P)
        a = ca.substitute(residual, u, 0)
        b = ca.jacobian(residual, u)
        if ca.depends_on(b, u):
            raise RuntimeError("the recursion's last step is not affine in u")
        U = -a / b
        u_phys = ca.substitute(U, Xy, ca.mtimes(ca.DM(co.S), y))
        aux = ca.vertcat(ch2, ch3, ch4) if obs else ca.SX.zeros(3)
        return u_phys, aux, (tuple(counts) if obs else None)

    def law_states_next(self, dhat, xc, theta, T):
        """The law states one sample of T s later, d_hat held over it (CasADi): exact where the
        states' own hold is (levelling), else the trapezoidal rule on xc' = A xc + B d_hat
        (which keeps a stable filter stable at any T)."""
        ls = self.law_states
        if ls.exact_hold is not None:
            a, b = ls.exact_hold(T)
            return a * xc + b * dhat[0]
        dh, x = ca.SX.sym("dh", 2), ca.SX.sym("x", self.nc)  # xc' = A x + B dh, A and B of theta only
        f = ls.dynamics(dh, x, theta)
        A, B = ca.jacobian(f, x), ca.jacobian(f, dh)
        eye = ca.DM.eye(self.nc)
        return ca.solve(eye - A * (T / 2), ca.mtimes(eye + A * (T / 2), xc) + ca.mtimes(B, dhat) * T)

    def theorem_conditions(self, gains):
        """Whether lambda_j > n_j*eps_j (scaled: lambda_j/omega > n_j*eps_j); None without observer."""
        if self.young_counts is None:
            return None
        if isinstance(gains, FamilyGains):  # dobc-reference: the recursion's gains by name
            v = self.vector(gains)
            lams, epss = v[4:6], v[6:8]
        elif isinstance(gains, Gains):
            lams, epss = gains.lam, gains.eps
        else:
            return None
        w = self.coordinates.omega
        return all(lam / w > n * eps for lam, n, eps in zip(lams, self.young_counts, epss))

    def gain_matrix(self, gains):
        """K with u = K @ [y; d_hat] (with levelling [y; d_hat; r_lp]), numpy (1, 6 + nc)."""
        return np.array(self.feedback(self.loop_vector(gains)), dtype=float).reshape(1, 6 + self.nc)
