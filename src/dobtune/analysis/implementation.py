"""How a design runs on a car: sampling, delay, actuator, sensors, noise and model error.

The tuned optimum is optimal for an ideal loop (continuous time, every state measured exactly,
an infinitely fast actuator, the exact car). :class:`Implementation` describes a realistic one;
:class:`ImplementedLoop` builds that loop for a design and gains, simulates it on the paper's
bump and computes what decides whether it works (:func:`assess`): stability of the implemented
loop, loop crossover and margins at the force input, and the noise-driven force RMS.

The model (every part optional; the defaults are the ideal loop)
------------------------------------------------------------------
* **Controller timing.** ``rate_hz`` None: a continuous-time controller. Otherwise the law and
  the observer run at ``rate_hz``, the force command is held between samples (zero-order hold)
  and reaches the actuator ``delay_samples`` samples after the measurement it was computed from
  (0: at once).
* **Observer.** Always the measurable form of docs/design.md 2.1: d_hat_j = p_j + l_j*y_(2j),
  p_j' = -lambda_j*p_j - l_j*(f_(2j)(y) + g_(2j)*u_obs + lambda_j*y_(2j)) driven by the
  reconstructed states and the force it believes applied (``observer_force``: ``commanded``, the
  command being held, or ``measured``, the actuator force sensor). In a sampled controller p is
  discretised exactly for inputs held over the sample: p+ = exp(-lambda T) p + (1 - exp(-lambda T))
  / lambda * v. Forward Euler would be unstable for lambda*T > 2 (lambda2 = 2829 1/s of the default
  tuning at 500 Hz is lambda*T = 5.7), so it would judge the discretisation, not the design.
* **Plant.** Continuous and LTI: between samples it is advanced exactly by the matrix
  exponential, the bump road included as the output of an exosystem (r = h/2*(a - c) with
  a' = 0, c' = -w s, s' = w c, started and stopped at the bump's breakpoints, which split a
  sample interval when they fall inside one). The integrals behind the RMS metrics are exact
  too (Van Loan's matrix exponential of the quadratic forms). Tests hold this against the
  project's CVODES simulation.
* **Actuator.** ``bandwidth_hz``: first-order lag f' = 2 pi bw (u - f) (None: f = u). ``saturation``:
  the command is clipped to +-saturation N; ``rate_limit``: the command moves at most
  rate_limit/rate_hz N per sample (both need a sampled controller; they act on the command the
  controller sends, so the observer's 'commanded' force is the clipped one).
* **Sensors.** ``full``: y1..y4 measured (the paper). ``practical``: body and wheel accelerometers
  and the suspension deflection y3. The law's inputs are then reconstructed by
  y2h' = Mb*a_body + Mus*a_wheel - w_l*y2h, y1h' = y2h - w_l*y1h (leaky double integration of
  y1'' = Mb*xs'' + Mus*xw'' with corner w_l = ``leak_rad_s``, default 1 rad/s: the absolute
  position y1 is not observable from these sensors, the leak keeps the estimate bounded) and the
  kinematic observer y3h' = y4h + k1*(y3 - y3h), y4h' = (a_body - a_wheel) + k2*(y3 - y3h) with
  k1 = 2 zeta w_f, k2 = w_f^2, zeta = 1/sqrt(2), w_f = 2 pi ``filter_hz`` (default 20 Hz): the
  steady-state Kalman filter of a double integrator driven by the measured relative acceleration.
  Sampled, the filter is discretised exactly for measurements held over the sample.
* **Noise.** Per measured signal: RMS, band limit (first-order low-pass at ``band_hz`` of white
  noise drawn at the sample rate, None: white at the sample rate), one seed. Quantisation per
  signal (a step) optional. Noise needs a sampled controller.
* **Car.** ``plant`` factors on the car the law runs on (body_mass, wheel_mass,
  spring_stiffness, tire_stiffness, damping); the law, observer and estimator keep the design car.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sla

from dobtune.errors import InputError, SimulationError
from dobtune.sim.metrics import METRIC_NAMES, rms
from dobtune.model.road import Bump
from dobtune.sim.simulate import SimOptions
from dobtune.model.vehicle import _KEYS as _CAR_KEYS

SENSOR_SETS = ("full", "practical")
OBSERVER_FORCES = ("commanded", "measured")
#: what the leak of the reconstructed y1 pulls it toward (practical set): ``road``, the
#: road-relative y1 the accelerometers imply through the tire load, or ``zero``
ANCHORS = ("road", "zero")
#: measured signals of each sensor set (a 'force' sensor is added when the observer is fed it)
SENSOR_SIGNALS = {"full": ("body", "wheel", "body_vel", "wheel_vel"),
                  "practical": ("body_acc", "wheel_acc", "deflection")}
#: performance signals, evaluated on the loop's states (SI units)
PERF_SIGNALS = ("acc", "force", "body", "wheel", "travel", "tire_load")
#: a pole whose real part is above -MARGINAL 1/s (time constant of 11 days) does not count as
#: stable: such modes are marginal in exact arithmetic (e.g. the body height a loop on relative
#: sensors cannot observe) and rounding decides their sign
MARGINAL = 1e-6
#: largest noise-loop order whose stationary covariance is solved in Kronecker form (nn^2 unknowns)
KRONECKER_MAX = 60
#: steps advanced at once by stacked matrix powers (linear loops without noise)
BLOCK = 64


def _number(key, v, *, positive=True, allow_none=True, integer=False, minimum=None):
    if v is None and allow_none:
        return None
    bad = isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v)
    if not bad and integer and float(v) != int(v):
        bad = True
    if not bad and positive and v <= 0:
        bad = True
    if not bad and minimum is not None and v < minimum:
        bad = True
    if bad:
        what = ("a whole number" if integer else "a number") + (
            " >= %g" % minimum if minimum is not None else " > 0" if positive else "")
        raise InputError(key=f"implementation.{key}", expected=what + (" or null" if allow_none else ""),
                         found=repr(v))
    return int(v) if integer else float(v)


@dataclass(frozen=True)
class Actuator:
    """Actuator between the force command and the car.

    Attributes
    ----------
    bandwidth_hz : float or None
        First-order lag corner, Hz (None: the force is the command).
    rate_limit : float or None
        Largest change of the command, N/s (None: none; needs a sampled controller).
    saturation : float or None
        Largest |command|, N (None: none; needs a sampled controller).
    observer_force : {'commanded', 'measured'}
        The force the observer is fed: the command, or the actuator's measured force.
    """

    bandwidth_hz: float | None = None
    rate_limit: float | None = None
    saturation: float | None = None
    observer_force: str = "commanded"

    def __post_init__(self):
        for k in ("bandwidth_hz", "rate_limit", "saturation"):
            object.__setattr__(self, k, _number(f"actuator.{k}", getattr(self, k)))
        if self.observer_force not in OBSERVER_FORCES:
            raise InputError(key="implementation.actuator.observer_force",
                             expected=" | ".join(OBSERVER_FORCES), found=repr(self.observer_force))


@dataclass(frozen=True)
class Sensors:
    """What is measured, how the law's inputs are reconstructed, and the noise.

    Attributes
    ----------
    set : {'full', 'practical'}
        ``full``: y1..y4 (the paper); ``practical``: ``body_acc``, ``wheel_acc`` (m/s^2) and
        ``deflection`` y3 (m). A ``force`` sensor (N) exists when the observer is fed it.
    noise : tuple of (signal, rms, band_hz)
        Additive noise per measured signal: RMS in the signal's unit, band limit in Hz (None:
        white at the sample rate).
    seed : int
        Seed of the noise.
    quantization : tuple of (signal, step)
        Measured value rounded to a multiple of step (signal's unit).
    leak_rad_s : float
        Corner of the leaky double integration giving y1, y2 (practical set), rad/s.
    filter_hz : float
        Bandwidth of the kinematic observer giving y3, y4 (practical set), Hz.
    """

    set: str = "full"
    noise: tuple = ()
    seed: int = 0
    quantization: tuple = ()
    leak_rad_s: float = 1.0
    filter_hz: float = 20.0
    anchor: str = "road"

    def __post_init__(self):
        if self.anchor not in ANCHORS:
            raise InputError(key="implementation.sensors.anchor", expected=" | ".join(ANCHORS),
                             found=repr(self.anchor))
        if self.set not in SENSOR_SETS:
            raise InputError(key="implementation.sensors.set", expected=" | ".join(SENSOR_SETS),
                             found=repr(self.set))
        object.__setattr__(self, "noise", tuple(
            (str(s), _number(f"sensors.noise.{s}.rms", r, allow_none=False),
             _number(f"sensors.noise.{s}.band_hz", b)) for s, r, b in self.noise))
        object.__setattr__(self, "quantization", tuple(
            (str(s), _number(f"sensors.quantization.{s}", q, allow_none=False)) for s, q in self.quantization))
        _number("sensors.seed", self.seed, positive=False, allow_none=False, integer=True, minimum=0)
        _number("sensors.leak_rad_s", self.leak_rad_s, allow_none=False)
        _number("sensors.filter_hz", self.filter_hz, allow_none=False)


@dataclass(frozen=True)
class Implementation:
    """One realistic implementation of a design (the defaults are the ideal loop).

    Attributes
    ----------
    name : str
    rate_hz : float or None
        Controller sample rate, Hz (None: continuous-time controller).
    delay_samples : int
        Computation delay, samples (needs ``rate_hz``).
    actuator : Actuator
    sensors : Sensors
    plant : tuple of (key, factor)
        Factors on the car the law runs on; keys as in vehicle files (``body_mass`` ...).
    """

    name: str = "ideal"
    rate_hz: float | None = None
    delay_samples: int = 0
    actuator: Actuator = field(default_factory=Actuator)
    sensors: Sensors = field(default_factory=Sensors)
    plant: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "rate_hz", _number("rate_hz", self.rate_hz))
        object.__setattr__(self, "delay_samples", _number("delay_samples", self.delay_samples, positive=False,
                                                          allow_none=False, integer=True, minimum=0))
        object.__setattr__(self, "plant", tuple((k, _number(f"plant.{k}", f, allow_none=False))
                                                for k, f in self.plant))
        for k, _ in self.plant:
            if k not in _CAR_KEYS:
                raise InputError(key=f"implementation.plant.{k}", expected="one of " + ", ".join(_CAR_KEYS),
                                 found=repr(k))
        if self.rate_hz is None:
            needs = [("delay_samples", self.delay_samples), ("actuator.rate_limit", self.actuator.rate_limit),
                     ("actuator.saturation", self.actuator.saturation), ("sensors.noise", self.sensors.noise),
                     ("sensors.quantization", self.sensors.quantization)]
            for k, v in needs:
                if v:
                    raise InputError(key=f"implementation.{k}", expected="a sampled controller (rate_hz)",
                                     found=f"{k} without rate_hz")
        signals = self.measured_signals()
        for what, items in (("noise", self.sensors.noise), ("quantization", self.sensors.quantization)):
            for s, *_ in items:
                if s not in signals:
                    raise InputError(key=f"implementation.sensors.{what}.{s}",
                                     expected="one of " + ", ".join(signals), found=repr(s))

    def measured_signals(self):
        """Names of the measured signals, in the order of the measurement vector."""
        extra = ("force",) if self.actuator.observer_force == "measured" else ()
        return SENSOR_SIGNALS[self.sensors.set] + extra

    @property
    def linear(self):
        """No saturation, rate limit or quantisation: the loop is linear."""
        return not (self.actuator.saturation or self.actuator.rate_limit or self.sensors.quantization)

    def car(self, vehicle):
        """The car the law runs on."""
        return vehicle.scaled(**{_CAR_KEYS[k][0]: f for k, f in self.plant})

    @classmethod
    def from_mapping(cls, data, source=None, name="implementation"):
        """Build from the file form (the docstring of this module names every key)."""
        def mapping(d, key, allowed):
            if d is None:
                return {}
            if not isinstance(d, dict):
                raise InputError(source=source, key=key, expected="a mapping", found=type(d).__name__)
            unknown = sorted(set(d) - set(allowed))
            if unknown:
                raise InputError(f"unknown key '{unknown[0]}'", source=source, key=f"{key}.{unknown[0]}",
                                 expected="one of " + ", ".join(allowed))
            return d
        try:
            d = mapping(data, "implementation", ("name", "rate_hz", "delay_samples", "actuator", "sensors",
                                                 "plant"))
            a = mapping(d.get("actuator"), "implementation.actuator",
                        ("bandwidth_hz", "rate_limit", "saturation", "observer_force"))
            s = mapping(d.get("sensors"), "implementation.sensors",
                        ("set", "noise", "seed", "quantization", "leak_rad_s", "filter_hz", "anchor"))
            noise = []
            for sig, spec in mapping(s.get("noise"), "implementation.sensors.noise", list(s.get("noise") or ())).items():
                spec = mapping(spec, f"implementation.sensors.noise.{sig}", ("rms", "band_hz"))
                if "rms" not in spec:
                    raise InputError("missing key 'rms'", source=source, key=f"implementation.sensors.noise.{sig}")
                noise.append((sig, spec["rms"], spec.get("band_hz")))
            quant = list(mapping(s.get("quantization"), "implementation.sensors.quantization",
                                 list(s.get("quantization") or ())).items())
            plant = list(mapping(d.get("plant"), "implementation.plant", list(_CAR_KEYS)).items())
            sens = Sensors(**{k: v for k, v in s.items() if k not in ("noise", "quantization")},
                           noise=tuple(noise), quantization=tuple(quant))
            return cls(name=str(d.get("name", name)), rate_hz=d.get("rate_hz"),
                       delay_samples=d.get("delay_samples", 0), actuator=Actuator(**a), sensors=sens,
                       plant=tuple(plant))
        except InputError as err:
            if err.source is None and source is not None:
                raise InputError(err.detail, source=source, key=err.key, expected=err.expected,
                                 found=err.found) from None
            raise

    def as_dict(self):
        a, s = self.actuator, self.sensors
        return {"name": self.name, "rate_hz": self.rate_hz, "delay_samples": self.delay_samples,
                "actuator": {"bandwidth_hz": a.bandwidth_hz, "rate_limit": a.rate_limit,
                             "saturation": a.saturation, "observer_force": a.observer_force},
                "sensors": {"set": s.set, "noise": {k: {"rms": r, "band_hz": b} for k, r, b in s.noise},
                            "seed": s.seed, "quantization": dict(s.quantization),
                            "leak_rad_s": s.leak_rad_s, "filter_hz": s.filter_hz, "anchor": s.anchor},
                "plant": dict(self.plant)}


#: noise of the practical sensors in the `typical` preset (RMS, white at the sample rate):
#: a body accelerometer at 0.05 m/s^2 (about 5% of the passive car's peak on the bump), a
#: wheel accelerometer at 0.5 m/s^2 and a deflection sensor at 0.1 mm.
TYPICAL_NOISE = (("body_acc", 0.05, None), ("wheel_acc", 0.5, None), ("deflection", 1e-4, None))

PRESETS = {
    "ideal": Implementation(),
    "typical": Implementation(name="typical", rate_hz=1000.0, delay_samples=1,
                              actuator=Actuator(bandwidth_hz=30.0, saturation=2500.0),
                              sensors=Sensors(set="practical", noise=TYPICAL_NOISE)),
}


def preset(name):
    """A named implementation (:data:`PRESETS`)."""
    if name not in PRESETS:
        raise InputError(key="implementation", expected="a file or one of " + ", ".join(PRESETS),
                         found=repr(name))
    return PRESETS[name]


# ---------------------------------------------------------------------------------------------
# The loop's blocks


def _jac(expr, syms):
    return np.array(ca.Function("j", [], [ca.densify(ca.jacobian(expr, syms))])()["o0"], dtype=float)


def _van_loan(F, Q, tau):
    """int_0^tau expm(F' s) Q expm(F s) ds: Van Loan's (1978) block exponential on a step short
    enough for it to be well conditioned (|F| tau <= 1), then doubled up to tau with
    W(2h) = W(h) + expm(F' h) W(h) expm(F h)."""
    n = F.shape[0]
    k = max(0, int(math.ceil(math.log2(max(np.linalg.norm(F, 1) * tau, 1e-300)))))
    h = tau / 2 ** k
    G = sla.expm(np.block([[-F.T, Q], [np.zeros((n, n)), F]]) * h)
    E = G[n:, n:]
    W = E.T @ G[:n, n:]
    for _ in range(k):
        W = W + E.T @ W @ E
        E = E @ E
    return W


class ImplementedLoop:
    """A design with its gains, run through an :class:`Implementation` on the paper's bump.

    Parameters
    ----------
    design : Design
        The controller, derived for ``design.vehicle`` (the design car).
    gains : Gains
    implementation : Implementation
    road : Bump, optional
        The road (default the paper's bump; only bumps are supported).
    plant : Vehicle, optional
        The car the law runs on before the implementation's ``plant`` factors (default the
        design car): a robust tuning's actual car.

    Attributes
    ----------
    sampled : bool
        Whether the controller is sampled (``rate_hz`` set).
    T : float or None
        Sample period, s.
    """

    def __init__(self, design, gains, implementation=None, road=None, plant=None):
        self.design, self.gains = design, gains
        self.impl = impl = implementation or Implementation()
        self.road = road if road is not None else Bump()
        if not isinstance(self.road, Bump):
            raise InputError(key="road", expected="a bump (the implementation model handles bumps exactly)",
                             found=type(self.road).__name__)
        self.plant = impl.car(design.vehicle if plant is None else plant)
        self.sampled = impl.rate_hz is not None
        self.T = 1.0 / impl.rate_hz if self.sampled else None
        self.msig = impl.measured_signals()
        self._flows = {}
        self._modal = None
        self._quant = [(self.msig.index(q), step) for q, step in impl.sensors.quantization]
        self._plant_block()
        self._controller_block()
        self._assemble()

    # --- plant + actuator: xc' = Ac xc + Bc uin + Ec r ------------------------------------------
    def _plant_block(self):
        car, act = self.plant, self.impl.actuator
        self.nxc = 4 + (1 if act.bandwidth_hz else 0)
        xc, uin, r = ca.SX.sym("xc", self.nxc), ca.SX.sym("u"), ca.SX.sym("r")
        y = xc[:4]
        f = xc[4] if act.bandwidth_hz else uin
        xdot = car.dynamics(y, f, ca.vertcat(r, r))
        if act.bandwidth_hz:
            xdot = ca.vertcat(xdot, 2 * math.pi * act.bandwidth_hz * (uin - f))
        out = car.outputs(y, f, r)
        m = (car.Mb + car.Mus)
        xw = (y[0] - car.Mb * y[2]) / m
        wheel_acc = (car.Ka * y[2] + car.Ca * y[3] - f - car.Kt * (xw - r)) / car.Mus
        vw = (y[1] - car.Mb * y[3]) / m
        vs = (y[1] + car.Mus * y[3]) / m
        meas = {"body": out["body"], "wheel": out["wheel"], "body_vel": vs, "wheel_vel": vw,
                "body_acc": out["acc"],
                "wheel_acc": wheel_acc, "deflection": y[2], "force": f}
        perf = {**out, "force": f}
        v = ca.vertcat(xc, uin, r)
        self._P = _jac(ca.vertcat(xdot), v)               # [Ac, Bc, Ec]
        self._M = _jac(ca.vertcat(*(meas[s] for s in self.msig)), v)
        self._Y = _jac(ca.vertcat(*(perf[s] for s in PERF_SIGNALS)), v)

    # --- estimator + observer + law, as a CasADi Function of the gains ---------------------------
    def _controller_block(self):
        """w = [p; xe]: w' = Aw w + Bm m + bo u_obs, u = Cw w + Dw m (continuous), and the sampled
        form w+ = Ad w + Bmd m + bod u_obs, all as CasADi expressions of the 8 gains."""
        design, impl = self.design, self.impl
        vd = design.vehicle  # the controller knows the design car only
        nm = len(self.msig)
        th = ca.SX.sym("gains", design.n_gains)
        m = ca.SX.sym("m", nm)
        uo = ca.SX.sym("u_obs")
        if impl.sensors.set == "full":
            # positions and velocities measured; y formed with the design car's masses
            xe = ca.SX.sym("xe", 0)
            yhat, xedot = ca.vertcat(vd.Mus * m[1] + vd.Mb * m[0], vd.Mus * m[3] + vd.Mb * m[2],
                                     m[0] - m[1], m[2] - m[3]), ca.SX(0, 1)
        else:
            xe = ca.SX.sym("xe", 4)
            s = impl.sensors
            ab, aw, dfl = m[0], m[1], m[2]
            wl, wf = s.leak_rad_s, 2 * math.pi * s.filter_hz
            k1, k2 = math.sqrt(2.0) * wf, wf ** 2
            e = dfl - xe[2]
            y1dd = vd.Mb * ab + vd.Mus * aw                 # = y1'' = -Kt*(xw - r)
            # the road-relative y1 = (Mb+Mus)*(xw - r) + Mb*y3, algebraic in the measurements
            y1_road = -(vd.Mb + vd.Mus) / vd.Kt * y1dd + vd.Mb * dfl
            anchor = y1_road if s.anchor == "road" else 0.0
            xedot = ca.vertcat(xe[1] + wl * (anchor - xe[0]), y1dd - wl * xe[1],
                               xe[3] + k1 * e, ab - aw + k2 * e)
            yhat = xe
        obs = design.uses_observer
        p = ca.SX.sym("p", 2 if obs else 0)
        A, B, E = vd.matrices()
        lam = th[4:6] if obs else None  # the observer's bandwidths (dobc's 8 gains)
        if obs:
            dhat, pdot = [], []
            for j, row in enumerate((1, 3)):
                l_j = lam[j] / E[row, j]
                dhat.append(p[j] + l_j * yhat[row])
                fj = sum(float(A[row, i]) * yhat[i] for i in range(4) if A[row, i] != 0)
                pdot.append(-lam[j] * p[j] - l_j * (fj + float(B[row, 0]) * uo + lam[j] * yhat[row]))
            dhat, pdot = ca.vertcat(*dhat), ca.vertcat(*pdot)
        else:
            dhat, pdot = ca.SX.zeros(2), ca.SX(0, 1)
        # the law's own states (levelling: r_lp' = (d_hat1 - r_lp)/tau), discretised with the rest
        xl = ca.SX.sym("r_lp", design.nc)
        xldot = design.controller_dynamics(dhat, xl, th) if design.nc else ca.SX(0, 1)
        K = design.feedback(th)
        u = ca.mtimes(K, ca.vertcat(yhat, dhat, xl))
        w = ca.vertcat(p, xe, xl)
        wdot = ca.vertcat(pdot, xedot, xldot)
        mats = [ca.densify(ca.jacobian(wdot, w)), ca.densify(ca.jacobian(wdot, m)),
                ca.densify(ca.jacobian(wdot, uo)), ca.densify(ca.jacobian(u, w)),
                ca.densify(ca.jacobian(u, m))]
        self.nw, self.np_ = w.numel(), p.numel()
        #: gains -> (Aw, Bm, bo, Cw, Dw) of the continuous controller
        self.controller = ca.Function("controller", [th], mats, ["gains"], ["Aw", "Bm", "bo", "Cw", "Dw"])
        if self.sampled:
            T = self.T
            # p: exact for inputs held over the sample; xe: exact ZOH (gain-independent)
            ne = xe.numel()
            if ne:
                Ae, Be = _jac(xedot, xe), _jac(xedot, m)
                G = sla.expm(np.block([[Ae, Be], [np.zeros((nm, ne + nm))]]) * T)
                xe_next = ca.mtimes(ca.DM(G[:ne, :ne]), xe) + ca.mtimes(ca.DM(G[:ne, ne:]), m)
            else:
                xe_next = ca.SX(0, 1)
            if obs:
                a = ca.exp(-lam * T)
                v = pdot + lam * p  # the input of p' = -lambda p + v
                p_next = a * p + (1 - a) / lam * v
            else:
                p_next = ca.SX(0, 1)
            if design.nc:
                xl_next = design.law_states_next(dhat, xl, th, T)
            else:
                xl_next = ca.SX(0, 1)
            wn = ca.vertcat(p_next, xe_next, xl_next)
            dm = [ca.densify(ca.jacobian(wn, w)), ca.densify(ca.jacobian(wn, m)),
                  ca.densify(ca.jacobian(wn, uo))]
            #: gains -> (Ad, Bmd, bod) of the sampled controller
            self.controller_sampled = ca.Function("controller_sampled", [th], dm, ["gains"], ["Ad", "Bmd", "bod"])

    # --- the closed loop ------------------------------------------------------------------------
    def _assemble(self):
        nxc, nw, nm = self.nxc, self.nw, len(self.msig)
        P, M, Y = self._P, self._M, self._Y
        Ac, Bc, Ec = P[:, :nxc], P[:, nxc], P[:, nxc + 1]
        Mx, Mu, Mr = M[:, :nxc], M[:, nxc], M[:, nxc + 1]
        Yx, Yu, Yr = Y[:, :nxc], Y[:, nxc], Y[:, nxc + 1]
        th = self.design.loop_vector(self.gains)
        Aw, Bm, bo, Cw, Dw = (np.array(v, dtype=float) for v in self.controller(th))
        Aw, Bm, bo = Aw.reshape(nw, nw), Bm.reshape(nw, nm), bo.reshape(nw)
        Cw, Dw = Cw.reshape(nw), Dw.reshape(nm)
        H, w = self.road.height, 2 * math.pi / self.road.duration
        rvec = np.array([0.5 * H, -0.5 * H, 0.0])           # r = rvec . e
        Om = np.array([[0, 0, 0], [0, 0, -w], [0, w, 0.0]])
        self.e_start = np.array([1.0, 1.0, 0.0])
        measured = self.impl.actuator.observer_force == "measured"
        fi = self.msig.index("force") if measured else None
        if not self.sampled:
            # X = [xc; e; w]; u = Cw w + Dw (Mx xc + Mu u + Mr r) solved for u
            den = 1.0 - Dw @ Mu
            n = nxc + 3 + nw
            ix, ie, iw = slice(0, nxc), slice(nxc, nxc + 3), slice(nxc + 3, n)
            Ux = np.zeros(n)
            Ux[ix] = Dw @ Mx / den
            Ux[ie] = (Dw @ Mr) * rvec / den
            Ux[iw] = Cw / den
            Mxx = np.zeros((nm, n))                           # m = Mxx X (u substituted)
            Mxx[:, ix], Mxx[:, ie] = Mx, np.outer(Mr, rvec)
            Mxx += np.outer(Mu, Ux)
            uobs = Mxx[fi] if measured else Ux
            A = np.zeros((n, n))
            A[ix, ix], A[ix, ie] = Ac, np.outer(Ec, rvec)
            A[ix] += np.outer(Bc, Ux)
            A[ie, ie] = Om
            A[iw, iw] = Aw
            A[iw] += Bm @ Mxx + np.outer(bo, uobs)
            self.A_cl = A
            perf = np.zeros((len(PERF_SIGNALS), n))
            perf[:, ix], perf[:, ie] = Yx, np.outer(Yr, rvec)
            perf += np.outer(Yu, Ux)
            self.n, self.ie, self.perf = n, ie, perf
            self.F, self.perf_flow = A, perf                    # the flow and its signals
            loop = [i for i in range(n) if not (nxc <= i < nxc + 3)]
            self.loop_index = loop
            # broken at the force command: v drives the plant (and the observer, when it is fed
            # the command); out comes the controller's u
            A0 = np.zeros((n, n))
            A0[ix, ix], A0[iw, iw] = Ac, Aw
            A0[iw, ix] = Bm @ Mx + (np.outer(bo, Mx[fi]) if measured else 0.0)
            B0 = np.zeros(n)
            B0[ix] = Bc
            B0[iw] = Bm @ Mu + (bo * Mu[fi] if measured else bo)
            C0 = np.zeros(n)
            C0[ix], C0[iw] = Dw @ Mx, Cw
            self.open_loop = (A0[np.ix_(loop, loop)], B0[loop], C0[loop], float(Dw @ Mu))
            return
        # sampled: X = [z; w; buf], z = [xc; h; e] flows, w and buf jump
        D = self.impl.delay_samples
        nz = nxc + 4
        n = nz + nw + D
        ix, ih, ie = slice(0, nxc), nxc, slice(nxc + 1, nxc + 4)
        iw, ib = slice(nz, nz + nw), slice(nz + nw, n)
        Ad, Bmd, bod = (np.array(v, dtype=float) for v in self.controller_sampled(th))
        Ad, Bmd, bod = Ad.reshape(nw, nw), Bmd.reshape(nw, nm), bod.reshape(nw)
        F = np.zeros((nz, nz))
        F[ix, ix], F[ix, ih], F[ix, ie] = Ac, Bc, np.outer(Ec, rvec)
        F[ie, ie] = Om
        self.F = F
        pf = np.zeros((len(PERF_SIGNALS), nz))
        pf[:, ix], pf[:, ih], pf[:, ie] = Yx, Yu, np.outer(Yr, rvec)
        self.perf_flow = pf
        self.perf = np.hstack([pf, np.zeros((len(PERF_SIGNALS), nw + D))])
        MX = np.zeros((nm, n))                                # m at the sample (force: the held one)
        MX[:, ix], MX[:, ih], MX[:, ie] = Mx, Mu, np.outer(Mr, rvec)
        # jump: X+ = SX X + Sm m + Su u; the gain-free skeleton here, the controller's matrices
        # placed by :meth:`jump_parts` (numpy here, CasADi in dobtune.tune.sampled)
        SX0 = np.eye(n)
        Su0 = np.zeros(n)
        SX0[ih, ih] = 0.0
        hsrc = np.zeros(n)  # h_new = hsrc X + hu u
        if D == 0:
            hu = 1.0
        else:
            hu = 0.0
            hsrc[nz + nw + D - 1] = 1.0
        SX0[ih] += hsrc
        Su0[ih] = hu
        if D:
            SX0[ib, ib] = 0.0
            Su0[nz + nw] = 1.0
            for k in range(1, D):
                SX0[nz + nw + k, nz + nw + k - 1] = 1.0
        SX0[iw, iw] = 0.0
        Pw = np.zeros((n, nw))
        Pw[iw, :] = np.eye(nw)
        self._skeleton = {"SX0": SX0, "Su0": Su0[:, None], "hsrc": hsrc[None, :], "hu": hu, "Pw": Pw,
                          "MX": MX, "measured": fi}
        SX, Sm, Su, UX, Um = self.jump_parts(Ad, Bmd, bod[:, None], Cw[None, :], Dw[None, :])
        Su, UX, Um = Su.ravel(), UX.ravel(), Um.ravel()
        self.n, self.nz, self.ie, self.ih = n, nz, ie, ih
        self.MX, self.UX, self.Um, self.SX, self.Sm, self.Su = MX, UX, Um, SX, Sm, Su
        self.Phi = self._flow(self.T)
        # linear loop: X_{k+1} = Phi (SX + Sm MX + Su (UX + Um MX)) X
        U = UX + Um @ MX
        self.J = self.jump_matrix((SX, Sm, Su[:, None], UX[None, :], Um[None, :]))
        self.M_cl = self.Phi @ self.J
        loop = [i for i in range(n) if not (nxc + 1 <= i < nxc + 4)]
        self.loop_index = loop
        A0 = self.Phi @ (SX + Sm @ MX)
        B0 = self.Phi @ Su
        self.open_loop = (A0[np.ix_(loop, loop)], B0[loop], U[loop], 0.0)

    def jump_parts(self, Ad, Bmd, bod, Cw, Dw, mtimes=np.matmul):
        """The sample update X+ = SX X + Sm m + Su u, u = UX X + Um m, from the sampled
        controller's matrices (Ad [nw, nw], Bmd [nw, nm], bod [nw, 1], Cw [1, nw], Dw [1, nm]):
        (SX, Sm, Su [n, 1], UX [1, n], Um [1, nm]). Numbers or CasADi expressions alike
        (``mtimes``: the matrix product of either)."""
        sk = self._skeleton
        Pw = sk["Pw"]
        SX = sk["SX0"] + mtimes(mtimes(Pw, Ad), Pw.T)
        Sm = mtimes(Pw, Bmd)
        Su = sk["Su0"]
        fi = sk["measured"]
        if fi is not None:  # the observer is fed the measured force, a column of m
            e = np.zeros((1, Sm.shape[1]))
            e[0, fi] = 1.0
            Sm = Sm + mtimes(mtimes(Pw, bod), e)
        else:               # ... or the command it sends: the held one, or the new u
            SX = SX + mtimes(mtimes(Pw, bod), sk["hsrc"])
            Su = Su + mtimes(Pw, bod) * sk["hu"]
        return SX, Sm, Su, mtimes(Cw, Pw.T), Dw

    def jump_matrix(self, parts, mtimes=np.matmul):
        """J of the linear loop's update X+ = J X (before the flow), from :meth:`jump_parts`."""
        SX, Sm, Su, UX, Um = parts
        MX = self._skeleton["MX"]
        return SX + mtimes(Sm, MX) + mtimes(Su, UX + mtimes(Um, MX))

    def _flow(self, tau):
        """The state transition over tau s without a jump (sampled: z flows, w and buf hold)."""
        key = round(tau, 15)
        if key in self._flows:
            return self._flows[key]
        self._flows[key] = P = self._flow_uncached(tau)
        return P

    def _flow_uncached(self, tau):
        if not self.sampled:
            return sla.expm(self.F * tau)
        P = np.eye(self.n)
        P[:self.nz, :self.nz] = sla.expm(self.F * tau)
        return P

    # --- analysis -------------------------------------------------------------------------------
    def loop_matrix(self):
        """The loop's transition matrix (sampled: per sample) or A_cl (continuous), road states removed."""
        M = self.M_cl if self.sampled else self.A_cl
        return M[np.ix_(self.loop_index, self.loop_index)]

    def spectral_radius(self):
        """Largest |eigenvalue| of the sampled loop's transition matrix (None: continuous)."""
        if not self.sampled:
            return None
        return float(np.max(np.abs(np.linalg.eigvals(self.loop_matrix()))))

    def max_real_pole(self):
        """Largest real part of the continuous loop's poles, 1/s (sampled: log(radius)/T)."""
        if self.sampled:
            return math.log(self.spectral_radius()) / self.T
        return float(np.max(np.linalg.eigvals(self.loop_matrix()).real))

    def stable(self):
        """Every pole's real part below -:data:`MARGINAL` 1/s (a sampled loop's: log|z|/T)."""
        return self.max_real_pole() < -MARGINAL

    def loop_transfer(self, omega):
        """L(j omega) = -(transfer from the force command back to the controller's command):
        the loop broken at the force, closed by L/(1 + L) in unity negative feedback."""
        A, B, C, Dv = self.open_loop
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        s = np.exp(1j * omega * self.T) if self.sampled else 1j * omega
        if self._modal is None:
            lam, V = np.linalg.eig(A)
            # modal form when well conditioned (O(n) per frequency), else plain solves
            self._modal = (lam, C @ V, np.linalg.solve(V, B)) if np.linalg.cond(V) < 1e8 else False
        if self._modal:
            lam, cv, vb = self._modal
            out = (cv * vb / (s[:, None] - lam[None])).sum(axis=1) + Dv
        else:
            n = A.shape[0]
            R = s[:, None, None] * np.eye(n)[None] - A[None]
            out = np.linalg.solve(R, np.broadcast_to(B, (s.size, n))[:, :, None])[:, :, 0] @ C + Dv
        return -out

    def margins(self):
        """Loop crossover and margins at the force input, python-control's conventions.

        Returns a dict: ``crossover`` (largest gain-crossover frequency, rad/s), ``gain_margin``
        (factor, the phase-crossover margin closest to 1 in log), ``phase_margin`` (deg, the
        crossover margin smallest in magnitude), ``delay_margin`` (s, smallest PM/omega over the
        crossovers; 0 when a phase margin is negative), and the lists they come from.
        """
        hi = math.pi / self.T if self.sampled else 1e6
        w = np.logspace(-2, math.log10(hi), 4000)
        if self.sampled:
            w[-1] = hi * (1 - 1e-9)
        L = self.loop_transfer(w)
        mag = np.abs(L)

        def brackets(g):
            """(grid index, log w below, log w above) of each sign change of g on the grid."""
            return [(k, math.log(w[k]), math.log(w[k + 1]))
                    for k in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]]

        wgc, pms = [], []
        for k, a, b in brackets(np.log(np.maximum(mag, 1e-300))):
            x = _refine(lambda lw: math.log(abs(self.loop_transfer(math.exp(lw))[0])), a, b)
            wk = math.exp(x)
            pm = (math.degrees(np.angle(self.loop_transfer(wk)[0])) + 180.0 + 180.0) % 360.0 - 180.0
            wgc.append(wk)
            pms.append(pm)
        wpc, gms = [], []
        # phase crossovers: phase = -180 (mod 360) <=> Im(L) = 0 with Re(L) < 0
        for k, a, b in brackets(L.imag):
            if L.real[k] >= 0 and L.real[k + 1] >= 0:
                continue
            x = _refine(lambda lw: float(self.loop_transfer(math.exp(lw))[0].imag), a, b)
            Lk = self.loop_transfer(math.exp(x))[0]
            if Lk.real < 0:
                wpc.append(math.exp(x))
                gms.append(1.0 / abs(Lk))
        res = {"crossover": max(wgc) if wgc else None, "gain_crossovers": wgc, "phase_margins": pms,
               "phase_crossovers": wpc, "gain_margins": gms}
        res["phase_margin"] = pms[int(np.argmin(np.abs(pms)))] if pms else None
        res["gain_margin"] = gms[int(np.argmin(np.abs(np.log(gms))))] if gms else None
        dms = [math.radians(pm) / wk for pm, wk in zip(pms, wgc)]
        res["delay_margin"] = (max(0.0, min(dms)) if dms else None)
        return res

    # --- simulation -----------------------------------------------------------------------------
    def simulate(self, options=None):
        """The loop on the bump from rest: an :class:`ImplementedRun`.

        The state is advanced one sample at a time (sampled controller) or one output step at a
        time (continuous controller, exact by the matrix exponential of the closed loop). A linear
        loop without noise is advanced in blocks of :data:`BLOCK` steps by stacked powers of its
        transition matrix; the bump's breakpoints split the interval they fall in.
        """
        options = options or SimOptions()
        T = self.T if self.sampled else options.dt
        N = int(round(options.t_end / T))
        if N < 1:
            raise InputError(key="rate_hz", expected=f"a sample period below t_end = {options.t_end}",
                             found=repr(self.impl.rate_hz))
        events = {}
        for i, b in enumerate(self.road.breakpoints):
            k = int(math.floor(b / T + 1e-9))
            if 0 <= k < N:
                events.setdefault(k, []).append((max(b - k * T, 0.0), i))
        n = self.n
        if self.sampled:
            J, Phi, M = self.J, self.Phi, self.M_cl
            Jn = self.Sm + np.outer(self.Su, self.Um)
        else:
            J, Jn = np.eye(n), None
            Phi = M = self._flow(T)
        noise = self._noise(N) if self.sampled else None
        nonlinear = self.sampled and not self.impl.linear
        state = {"u_prev": 0.0}
        pre, post = np.empty((N, n)), np.empty((N, n))
        special = []  # (k, [(state at piece start, piece length)])
        X = np.zeros(n)
        powers = None
        k = 0
        stops = sorted(events) + [N]
        for stop in stops:
            # regular steps k .. stop-1
            if nonlinear:
                self._nonlinear_steps(X, k, stop, noise, state, pre, post)
                X = Phi @ post[stop - 1] if stop > k else X
            elif noise is not None:
                Gn = Phi @ Jn
                for j in range(k, stop):
                    pre[j] = X
                    X = M @ X + Gn @ noise[j]
                    if j % 256 == 0:
                        self._check(X, j * T)
                post[k:stop] = pre[k:stop] @ J.T + noise[k:stop] @ Jn.T
            else:
                if powers is None:
                    powers = np.empty((BLOCK, n, n))
                    powers[0] = np.eye(n)
                    for j in range(1, BLOCK):
                        powers[j] = M @ powers[j - 1]
                    MB = M @ powers[-1]
                for j in range(k, stop, BLOCK):
                    c = min(BLOCK, stop - j)
                    pre[j:j + c] = powers[:c] @ X
                    X = MB @ X if c == BLOCK else M @ pre[j + c - 1]
                    self._check(X, j * T)
                post[k:stop] = pre[k:stop] @ J.T
            if stop == N:
                break
            pre[stop] = X
            Xj = (self._jump(X, None if noise is None else noise[stop], state) if nonlinear
                  else J @ X + (Jn @ noise[stop] if noise is not None else 0.0))
            pieces, t0 = [], 0.0
            for tb, i in sorted(events[stop]):
                if tb > t0 + 1e-15:
                    pieces.append((Xj.copy(), tb - t0))
                    Xj = self._flow(tb - t0) @ Xj
                Xj[self.ie] = self.e_start if i == 0 else 0.0
                if tb <= 1e-15:
                    post[stop] = Xj
                t0 = tb
            if tb > 1e-15:
                post[stop] = pieces[0][0]
            if T - t0 > 1e-15:
                pieces.append((Xj.copy(), T - t0))
                Xj = self._flow(T - t0) @ Xj
            special.append((stop, pieces))
            X = Xj
            k = stop + 1
        # exact integrals: sum over intervals of c e^{Fs} z z' e^{F's} c' = c VL(F', sum z z') c',
        # one Van Loan exponential per distinct interval length
        nz = self.nz if self.sampled else n
        regular = np.ones(N, dtype=bool)
        regular[[s for s, _ in special]] = False
        Zr = post[regular, :nz]
        groups = {T: Zr.T @ Zr}
        for _, pieces in special:
            for Z, tau in pieces:
                key = T if abs(tau - T) < 1e-12 * T else tau
                groups[key] = groups.get(key, 0.0) + np.outer(Z[:nz], Z[:nz])
        G = sum(_van_loan(self.F.T, Q, tau) for tau, Q in groups.items())
        ints = {name: float(c @ G @ c) for name, c in zip(PERF_SIGNALS, self.perf_flow)}
        stride = max(1, int(round(options.dt / T)))
        grid = np.arange(0, N, stride)
        S = post[grid] @ self.perf.T                   # signals just after each output sample
        sig = {name: S[:, i] for i, name in enumerate(PERF_SIGNALS)}
        return ImplementedRun(grid * T, sig, ints, N * T, self.impl, self.gains, post[grid])

    def _jump(self, X, noise, state):
        """The sample update with the nonlinear parts: measure (noise, quantisation), compute
        the law, limit its rate and clip it, update the controller and the held command."""
        m = self.MX @ X
        if noise is not None:
            m = m + noise
        u = self._command(m, X, state)
        return self.SX @ X + self.Sm @ m + self.Su * u

    def _command(self, m, X, state):
        """Quantise m in place; the law's command after the rate limit and the saturation."""
        act = self.impl.actuator
        for i, q in self._quant:
            m[i] = q * np.round(m[i] / q)
        u = float(self.UX @ X + self.Um @ m)
        if act.rate_limit:
            du = act.rate_limit * self.T
            u = min(max(u, state["u_prev"] - du), state["u_prev"] + du)
        if act.saturation:
            u = min(max(u, -act.saturation), act.saturation)
        state["u_prev"] = u
        return u

    def _nonlinear_steps(self, X, k, stop, noise, state, pre, post):
        """Samples k .. stop-1 of a loop with saturation, rate limit or quantisation: pre- and
        post-jump states written into ``pre`` and ``post``."""
        if stop <= k:
            return
        Phi = self.Phi
        A1, B1, c1 = Phi @ self.SX, Phi @ self.Sm, Phi @ self.Su
        MX = self.MX
        mm = np.empty((stop - k, MX.shape[0]))
        uu = np.empty(stop - k)
        for j in range(k, stop):
            pre[j] = X
            m = MX @ X
            if noise is not None:
                m += noise[j]
            u = self._command(m, X, state)
            mm[j - k], uu[j - k] = m, u
            X = A1 @ X + B1 @ m + c1 * u
            if j % 256 == 0:
                self._check(X, j * self.T)
        post[k:stop] = pre[k:stop] @ self.SX.T + mm @ self.Sm.T + np.outer(uu, self.Su)

    @staticmethod
    def _check(X, t):
        if not np.all(np.isfinite(X)) or np.max(np.abs(X)) > 1e12:
            raise SimulationError(f"the implemented loop diverged (at t = {t:.4g} s)")

    def _noise(self, N):
        """Measurement noise [N, nm] (None: none): first-order low-passed white noise, unit
        variance in steady state, scaled to each signal's RMS; reproducible from the seed."""
        s = self.impl.sensors
        if not s.noise:
            return None
        rng = np.random.default_rng(s.seed)
        out = np.zeros((N, len(self.msig)))
        for name, r, band in s.noise:
            e = rng.standard_normal(N)
            if band is not None and band < 0.5 / self.T:
                a = math.exp(-2 * math.pi * band * self.T)
                from scipy.signal import lfilter
                x, _ = lfilter([math.sqrt(1 - a * a)], [1, -a], e[1:], zi=[a * e[0]])
                e = np.concatenate([[e[0]], x])
            out[:, self.msig.index(name)] = r * e
        return out

    def noise_filters(self):
        """(a, b) per measured signal: the noise used at a sample is n+ = a n + b e, e white of unit
        variance (a = 0, b = RMS for white noise), so its stationary RMS is the signal's."""
        nm = len(self.msig)
        a, b = np.zeros(nm), np.zeros(nm)
        for name, r, band in self.impl.sensors.noise:
            i = self.msig.index(name)
            if band is not None and band < 0.5 / self.T:
                a[i] = math.exp(-2 * math.pi * band * self.T)
                b[i] = r * math.sqrt(1 - a[i] ** 2)
            else:
                b[i] = r
        return a, b

    def noise_system(self):
        """The linear loop driven by the sensor noise alone (road flat), as matrices: the state
        xi = [X (road states removed); n] (n: the noise used at the next sample) with
        xi+ = A xi + B e, e white of unit variance, and the jumped state J X + Jn n = Cxi xi:
        (A, B, Cxi); None without noise or with a continuous controller."""
        if not (self.sampled and self.impl.sensors.noise):
            return None
        nm, idx = len(self.msig), self.loop_index
        Jn = self.Sm + np.outer(self.Su, self.Um)
        a, b = self.noise_filters()
        n = len(idx)
        A = np.block([[self.M_cl[np.ix_(idx, idx)], (self.Phi @ Jn)[idx]], [np.zeros((nm, n)), np.diag(a)]])
        B = np.vstack([np.zeros((n, nm)), np.diag(b)])
        return A, B, np.hstack([self.J[:, idx], Jn])

    def noise_covariance(self, samples=None):
        """Covariance of xi (:meth:`noise_system`): stationary (``samples`` None: the discrete
        Lyapunov equation P = A P A' + B B', solved as one dense linear system in Kronecker form,
        exact where scipy's solver is ill-conditioned for stiff designs), or the list of the
        first ``samples`` covariances of the run from rest (P_0: loop state zero, noise at its
        stationary variance, as :meth:`simulate` draws it). None without noise or when the loop
        is unstable (stationary)."""
        sys = self.noise_system()
        if sys is None:
            return None
        A, B, _ = sys
        Q = B @ B.T
        nn, nl = A.shape[0], len(self.loop_index)
        if samples is not None:
            a, b = self.noise_filters()
            P = np.zeros((nn, nn))
            P[nl:, nl:] = np.diag(b ** 2 / (1 - a ** 2))
            out = []
            for _ in range(samples):
                out.append(P)
                P = A @ P @ A.T + Q
            return out
        if not self.stable():
            return None
        if nn > KRONECKER_MAX:  # the dense system has nn^2 unknowns: scipy's solver beyond this
            return sla.solve_discrete_lyapunov(A, Q)
        return np.linalg.solve(np.eye(nn * nn) - np.kron(A, A), Q.reshape(-1)).reshape(nn, nn)

    def noise_mean_square(self, signal, samples=None):
        """Mean square of a :data:`PERF_SIGNALS` signal driven by the sensor noise alone, averaged
        over continuous time (between samples too: the Van Loan weight of the flow, as the bump's
        integrals): stationary (``samples`` None), or the expectation over the first ``samples``
        samples of a run from rest (:meth:`noise_covariance`). For a linear loop the expected
        integral of the squared signal over a noisy run is the noise-free run's plus this times
        the horizon (the cross term has zero mean). None as :meth:`noise_covariance`."""
        P = self.noise_covariance(samples)
        if P is None:
            return None
        _, _, C = self.noise_system()
        c = self.perf_flow[PERF_SIGNALS.index(signal)]
        Cz = C[:self.nz]
        W = Cz.T @ _van_loan(self.F, np.outer(c, c), self.T) @ Cz
        if samples is None:
            return float(np.sum(W * P)) / self.T
        return float(sum(np.sum(W * Pk) for Pk in P)) / (samples * self.T)

    def noise_force_rms(self):
        """Steady-state RMS of the applied force driven by the sensor noise alone (road flat),
        just after each sample, from the stationary covariance (:meth:`noise_covariance`); None
        without noise or when the loop is unstable."""
        P = self.noise_covariance()
        if P is None:
            return None
        _, _, C = self.noise_system()
        # force just after the sample: perf row 'force' of the jumped state; the stationary n
        # has variance b^2/(1-a^2) = r^2, as the simulated one
        c = self.perf[PERF_SIGNALS.index("force")] @ C
        return float(math.sqrt(max(c @ P @ c, 0.0)))


def _refine(f, a, b):
    """A root of f on [a, b] (sign change assumed) by bisection with secant steps."""
    from scipy.optimize import brentq
    try:
        return brentq(f, a, b, xtol=1e-12, rtol=1e-12)
    except ValueError:
        return 0.5 * (a + b)


@dataclass
class ImplementedRun:
    """One simulation of an :class:`ImplementedLoop`.

    Attributes
    ----------
    time : ndarray
        Output times (sample instants on the output grid), s.
    signals : dict of ndarray
        :data:`PERF_SIGNALS` just after each output sample, SI units.
    integrals : dict of float
        Exact time integrals of the squared signals over the horizon.
    t_end : float
    implementation : Implementation
    gains : Gains
    states : ndarray (N, n)
        The loop's state just after each output sample (y1..y4 first).
    """

    time: np.ndarray
    signals: dict
    integrals: dict
    t_end: float
    implementation: Implementation
    gains: object
    states: np.ndarray

    def metrics(self):
        """:data:`dobtune.sim.metrics.METRIC_NAMES`: RMS from the exact integrals, peaks on the output grid."""
        s, q, T = self.signals, self.integrals, self.t_end
        peak = lambda a: float(np.max(np.abs(a)))  # noqa: E731
        out = {"acc_rms": rms(q["acc"], T), "acc_peak": peak(s["acc"]), "body_travel_peak": peak(s["body"]),
               "susp_travel_peak": peak(s["travel"]), "wheel_travel_peak": peak(s["wheel"]),
               "force_peak": peak(s["force"]), "force_rms": rms(q["force"], T),
               "tire_load_rms": rms(q["tire_load"], T)}
        return {k: out[k] for k in METRIC_NAMES}


# ---------------------------------------------------------------------------------------------
# Assessment


@dataclass
class Rung:
    """One design through one implementation.

    Attributes
    ----------
    name : str
    stable : bool
        The linear parts of the implemented loop are stable (saturation and noise aside).
    spectral_radius : float or None
        Of the sampled loop's transition matrix (None: continuous controller).
    max_real_pole : float
        Largest real part of the loop's poles, 1/s (sampled: log(spectral radius)/T).
    margins : dict
        :meth:`ImplementedLoop.margins` (crossover rad/s, gain margin factor, phase margin deg,
        delay margin s).
    noise_force_rms : float or None
        Steady-state force RMS from the sensor noise alone, N (None: no noise, or unstable).
    metrics : dict or None
        On the bump (None when unstable).
    implementation : Implementation
    """

    name: str
    stable: bool
    spectral_radius: float | None
    max_real_pole: float
    margins: dict
    noise_force_rms: float | None
    metrics: dict | None
    implementation: Implementation

    def as_dict(self):
        f = lambda v: v if v is None or math.isfinite(v) else None  # noqa: E731
        mg = self.margins
        return {"name": self.name, "stable": bool(self.stable), "spectral_radius": f(self.spectral_radius),
                "max_real_pole": f(self.max_real_pole), "crossover": f(mg["crossover"]) if mg["crossover"] else None,
                "margins": {"gain": mg["gain_margin"], "phase_deg": mg["phase_margin"],
                            "delay_s": mg["delay_margin"]},
                "noise_force_rms": self.noise_force_rms, "metrics": self.metrics,
                "implementation": self.implementation.as_dict()}


def assess(design, gains, implementation, options=None, *, road=None, plant=None):
    """Stability, margins, noise-driven force RMS and (when stable) the bump metrics of a design
    run through ``implementation`` (on ``plant``, default the design car): a :class:`Rung`."""
    loop = ImplementedLoop(design, gains, implementation, road, plant=plant)
    stable = loop.stable()
    metrics = None
    if stable:
        metrics = loop.simulate(options).metrics()
    return Rung(implementation.name, stable, loop.spectral_radius(), loop.max_real_pole(), loop.margins(),
                loop.noise_force_rms(), metrics, implementation)


def noise_levels(vehicle, fraction=0.01, road=None):
    """``fraction`` of the passive car's peaks of the full sensor set's signals (body and wheel
    positions and velocities) on the bump: design-independent noise RMS levels,
    ((signal, rms, None), ...)."""
    from dobtune.model.design import Design, Gains
    loop = ImplementedLoop(Design(vehicle, "passive"), Gains(), Implementation(), road)
    run = loop.simulate()
    # passive: no force, and these signals do not depend on the road
    peaks = np.max(np.abs(run.states[:, :4] @ loop._M[:, :4].T), axis=0)
    return tuple((name, float(fraction * p), None) for name, p in zip(SENSOR_SIGNALS["full"], peaks))


def ladder(vehicle, road=None):
    """The rungs of `dobtune assess`: ideal; 5 kHz, 1 kHz, 500 Hz with and without one sample of
    delay; continuous-time control with 100, 30, 10 Hz actuators (observer fed the commanded,
    then the measured force); 1% noise (5 kHz, full sensors, RMS 1% of the passive car's peaks);
    body mass and tire stiffness -20% and +20% (continuous-time control); `typical`."""
    rungs = [Implementation()]
    for rate in (5000.0, 1000.0, 500.0):
        for d in (0, 1):
            rungs.append(Implementation(name=f"{rate / 1000:g} kHz" + (", 1 sample delay" if d else ""),
                                        rate_hz=rate, delay_samples=d))
    for force in OBSERVER_FORCES:
        for bw in (100.0, 30.0, 10.0):
            rungs.append(Implementation(name=f"actuator {bw:g} Hz ({force} force)",
                                        actuator=Actuator(bandwidth_hz=bw, observer_force=force)))
    rungs.append(Implementation(name="noise 1%", rate_hz=5000.0,
                                sensors=Sensors(noise=noise_levels(vehicle, 0.01, road))))
    for key, label in (("body_mass", "body mass"), ("tire_stiffness", "tire stiffness")):
        for f in (0.8, 1.2):
            rungs.append(Implementation(name=f"{label} {100 * (f - 1):+.0f}%", plant=((key, f),)))
    rungs.append(PRESETS["typical"])
    return rungs


def assess_ladder(design, gains, options=None, *, road=None, rungs=None):
    """:func:`assess` on every rung of :func:`ladder` (or ``rungs``): a list of :class:`Rung`."""
    rungs = rungs if rungs is not None else ladder(design.vehicle, road)
    return [assess(design, gains, impl, options, road=road) for impl in rungs]
