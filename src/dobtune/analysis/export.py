"""The controller as it runs on the car: the discrete-time linear law of a design through an
implementation (docs/export.md).

At the implementation's rate 1/T the controller is

    x[k+1] = A x[k] + B y[k],    u[k] = C x[k] + D y[k]

with y[k] the implementation's sensor signals sampled at sample k and u[k] the force command,
applied through a zero-order hold from sample k + ``delay_samples``. The matrices are read off
the sample update that :class:`~dobtune.analysis.implementation.ImplementedLoop` assembles
(``SX``, ``Sm``, ``Su``, ``UX``, ``Um``: the exact ZOH discretisation of the estimator, the
measurable-form observer, the levelling filter), so the exported law is the one the tool
simulates and tunes, not a re-derivation of it. The controller's state is the loop's controller
state, plus the command history when the observer is fed the commanded force after a delay
(the observer then needs the command that reaches the actuator, u[k - delay_samples]).

Saturation, rate limit, quantisation and noise are not part of the linear law; the export
states the saturation level. :func:`export_controller` checks the export by simulating the
tool's sampled loop (its car, actuator, hold and delay, exact between samples) with the exported
matrices in place of its controller, against the implementation model's own run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla

from dobtune.analysis.implementation import ImplementedLoop
from dobtune.errors import DobtuneError, InputError
from dobtune.sim.metrics import rms
from dobtune.sim.trajectory import SimOptions

#: the ``format`` of an exported controller
EXPORT_FORMAT = "dobtune-controller/1"
#: the check's numbers and the relative agreement they must reach
CHECK_METRICS = ("acc_rms", "susp_travel_peak", "force_peak")
CHECK_TOLERANCE = 1e-6
#: (unit, definition) of each signal an implementation can measure (its own names)
SIGNALS = {
    "body_acc": ("m/s^2", "absolute body acceleration xs'' (accelerometer on the body, gravity removed)"),
    "wheel_acc": ("m/s^2", "absolute wheel acceleration xw'' (accelerometer on the wheel, gravity removed)"),
    "deflection": ("m", "suspension deflection xs - xw, from static equilibrium"),
    "body": ("m", "absolute body displacement xs, from static equilibrium"),
    "wheel": ("m", "absolute wheel displacement xw, from static equilibrium"),
    "body_vel": ("m/s", "absolute body velocity xs'"),
    "wheel_vel": ("m/s", "absolute wheel velocity xw'"),
    "force": ("N", "measured actuator force (+ pushes the body up and the wheel down)"),
}
OUTPUT = {"name": "force_command", "unit": "N", "sign": "+ pushes the body up and the wheel down"}
NOTES = ("Linear part only: saturation (clip |u| to the saturation level, N), rate limit, "
         "quantisation and sensor noise are not in A, B, C, D.",
         "u[k] is computed from y[k] and applied through a zero-order hold from sample k + delay_samples.")


class ExportRefused(DobtuneError, RuntimeError):
    """No export: the implemented loop is unstable, or the exported law does not reproduce the
    implementation model (``mismatch``)."""

    def __init__(self, message, mismatch=False):
        super().__init__(message)
        self.mismatch = mismatch


@dataclass
class ExportedController:
    """A discrete-time linear controller and what it was built for.

    Attributes
    ----------
    A, B, C, D : ndarray
        x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k]; shapes (n, n), (n, m), (1, n), (1, m).
    rate_hz : float
    delay_samples : int
    inputs : list of dict
        {name, unit, definition} of each y component, in order.
    saturation : float or None
        The command's clip level, N (not part of the linear law).
    implementation : dict
        The implementation block it was built for (``Implementation.as_dict()``).
    design : dict
        The design file's mapping (:meth:`~dobtune.model.designfile.DesignFile.to_dict`).
    check : dict or None
        The bump metrics of the exported law in the tool's sampled loop and of the
        implementation model (:func:`export_controller`).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    rate_hz: float
    delay_samples: int
    inputs: list
    saturation: float | None
    implementation: dict
    design: dict
    check: dict | None = None

    def as_dict(self):
        """The JSON form (format ``dobtune-controller/1``, docs/export.md)."""
        rows = lambda M: [[float(v) for v in r] for r in np.atleast_2d(M)]  # noqa: E731
        return {"format": EXPORT_FORMAT, "rate_hz": self.rate_hz, "delay_samples": self.delay_samples,
                "inputs": list(self.inputs), "output": dict(OUTPUT),
                "A": rows(self.A), "B": rows(self.B), "C": rows(self.C), "D": rows(self.D),
                "saturation": self.saturation, "notes": list(NOTES),
                "implementation": self.implementation, "design": self.design, "check": self.check}

    def mat_dict(self):
        """The same for ``scipy.io.savemat``: matrices as arrays, ``Ts`` = 1/rate_hz for
        ``ss(A, B, C, D, Ts)``, names as cell arrays, the rest as JSON text in ``metadata``."""
        import json

        meta = {k: v for k, v in self.as_dict().items() if k not in ("A", "B", "C", "D")}
        cell = lambda xs: np.array(list(xs), dtype=object)  # noqa: E731
        return {"A": np.atleast_2d(self.A), "B": np.atleast_2d(self.B), "C": np.atleast_2d(self.C),
                "D": np.atleast_2d(self.D), "Ts": 1.0 / self.rate_hz, "rate_hz": self.rate_hz,
                "delay_samples": float(self.delay_samples), "format": EXPORT_FORMAT,
                "input_names": cell(i["name"] for i in self.inputs),
                "input_units": cell(i["unit"] for i in self.inputs),
                "output_name": OUTPUT["name"], "output_unit": OUTPUT["unit"],
                "saturation": math.nan if self.saturation is None else float(self.saturation),
                "metadata": json.dumps(meta)}


def linear_part(implementation):
    """``implementation`` without saturation, rate limit, quantisation and noise: the loop whose
    controller is the exported linear law."""
    act = replace(implementation.actuator, saturation=None, rate_limit=None)
    sens = replace(implementation.sensors, noise=(), quantization=())
    return replace(implementation, actuator=act, sensors=sens)


def controller_matrices(loop):
    """(A, B, C, D) of the sampled controller of an :class:`ImplementedLoop`, from its sample
    update X+ = SX X + Sm m + Su u, u = UX X + Um m (X = [plant; held force; road; controller;
    delay line]). The controller's state is the loop's controller states, and the delay line
    when the controller reads it (the observer fed the delayed commanded force)."""
    if not loop.sampled:
        raise InputError(key="implementation.rate_hz", expected="a sampled controller (rate_hz) to export",
                          found="a continuous-time controller (rate_hz null)")
    nz, n = loop.nz, loop.n
    SX, Sm, Su, UX, Um = loop.SX, loop.Sm, loop.Su.ravel(), loop.UX.ravel(), loop.Um.ravel()
    ctrl = list(range(nz, n))
    nw = n - nz - loop.impl.delay_samples
    reads_line = np.any(SX[np.ix_(ctrl[:nw], ctrl[nw:])] != 0) if n - nz > nw else False
    keep = ctrl if reads_line else ctrl[:nw]
    # the controller reads the plant only through the measurements m
    if np.any(SX[np.ix_(keep, range(nz))] != 0) or np.any(UX[:nz] != 0):
        raise RuntimeError("the loop's controller update reads plant states directly")
    A = SX[np.ix_(keep, keep)] + np.outer(Su[keep], UX[keep])
    B = Sm[keep] + np.outer(Su[keep], Um)
    return A, B, UX[keep][None, :], Um[None, :]


def export_controller(design, gains, implementation, design_record=None, *, check=True, road=None):
    """The exported controller of ``design`` with ``gains`` through ``implementation``.

    Parameters
    ----------
    design : Design
    gains : Gains or FamilyGains or None
    implementation : Implementation
        Sampled (``rate_hz`` set); its saturation and noise are stated, not exported.
    design_record : dict, optional
        The design file's mapping stored under ``design`` (default: built from the design).
    check : bool
        Simulate the paper's bump (T = 3 s) with the exported law in the tool's sampled loop and
        with the implementation model: :class:`ExportRefused` unless they agree to
        :data:`CHECK_TOLERANCE` (relative).

    Returns
    -------
    ExportedController
    """
    from dobtune.model.designfile import DesignFile

    loop = ImplementedLoop(design, gains, linear_part(implementation), road)
    A, B, C, D = controller_matrices(loop)
    if design_record is None:
        design_record = DesignFile.from_design(design, gains).to_dict()
    inputs = [{"name": s, "unit": SIGNALS[s][0], "definition": SIGNALS[s][1]} for s in loop.msig]
    out = ExportedController(A, B, C, D, float(implementation.rate_hz), int(implementation.delay_samples),
                             inputs, implementation.actuator.saturation, implementation.as_dict(), design_record)
    if check:
        out.check = check_export(loop, out)
    return out


def check_export(loop, ctrl, options=None):
    """The ``check`` block: :data:`CHECK_METRICS` of ``ctrl`` run in ``loop``'s sampled loop
    (:func:`simulate_exported`) and of ``loop`` itself; :class:`ExportRefused` when the loop is
    unstable or they differ by more than :data:`CHECK_TOLERANCE` relative."""
    options = options or SimOptions()
    if not loop.stable():
        raise ExportRefused(f"the design is unstable on implementation '{loop.impl.name}' (spectral radius "
                            f"{loop.spectral_radius():.6g} > 1): nothing exported")
    ref = loop.simulate(options).metrics()
    mine = simulate_exported(loop, ctrl, options)
    diff = max(abs(mine[k] - ref[k]) / max(abs(ref[k]), 1e-12) for k in CHECK_METRICS)
    out = {k: mine[k] for k in CHECK_METRICS}
    out.update({"road": loop.road.describe(), "t_end": options.t_end, "dt": options.dt,
                "simulated_by": "the tool's sampled loop (car and actuator exact between samples, zero-order "
                                "hold, the delay) with this A, B, C, D",
                "implementation_model": {k: ref[k] for k in CHECK_METRICS},
                "implementation_model_is": "ImplementedLoop on the implementation without saturation, rate "
                                           "limit, quantisation and noise (the loop of the linear law)",
                "relative_difference": diff, "tolerance": CHECK_TOLERANCE})
    if not diff <= CHECK_TOLERANCE:
        raise ExportRefused(f"the exported controller does not reproduce the implementation model "
                            f"(relative difference {diff:.3g} > {CHECK_TOLERANCE:g}): nothing exported",
                            mismatch=True)
    return out


def closed_loop(loop, ctrl):
    """The sampled loop of ``loop``'s car, actuator, hold and delay with ``ctrl`` as controller:
    (J, nz) with Y+ = J Y at a sample, Y = [z (plant, held force, road); x; delay line], z then
    flowing as in ``loop`` (generator ``loop.F``) with x and the line held."""
    nz, nx, nd = loop.nz, ctrl.A.shape[0], ctrl.delay_samples
    n = nz + nx + nd
    Mz = loop.MX[:, :nz]
    iz, ix, ib = slice(0, nz), slice(nz, nz + nx), slice(nz + nx, n)
    U = np.zeros(n)                       # u = U Y
    U[iz], U[ix] = (ctrl.D @ Mz).ravel(), ctrl.C.ravel()
    J = np.zeros((n, n))
    J[iz, iz] = np.eye(nz)
    J[ix, iz], J[ix, ix] = ctrl.B @ Mz, ctrl.A
    J[loop.ih] = 0.0
    if nd == 0:
        J[loop.ih] = U                    # the new command is held at once
    else:
        J[loop.ih, nz + nx + nd - 1] = 1.0  # the command of delay_samples ago
        J[nz + nx] = U
        for k in range(1, nd):
            J[nz + nx + k, nz + nx + k - 1] = 1.0
    return J, nz


def _gramian(F, Q, tau):
    """int_0^tau expm(F' s) Q expm(F s) ds (Van Loan 1978), on a step halved until |F| h <= 1 and
    doubled back, so the block exponential stays well conditioned."""
    n = F.shape[0]
    halvings = max(0, math.ceil(math.log2(max(np.linalg.norm(F, 1) * tau, 1.0))))
    h = tau / 2.0 ** halvings
    V = sla.expm(np.block([[-F.T, Q], [np.zeros((n, n)), F]]) * h)
    E, W = V[n:, n:], V[n:, n:].T @ V[:n, n:]
    for _ in range(halvings):
        W, E = W + E.T @ W @ E, E @ E
    return W


def simulate_exported(loop, ctrl, options=None):
    """``ctrl`` run on ``loop``'s car on its bump from rest: {acc_rms, susp_travel_peak, force_peak,
    ...} with the implementation model's conventions (RMS from the exact integrals between samples,
    peaks just after the samples of the output grid)."""
    from dobtune.analysis.implementation import PERF_SIGNALS

    options = options or SimOptions()
    J, nz = closed_loop(loop, ctrl)
    T, F = loop.T, loop.F
    N = int(round(options.t_end / T))
    flows = {}

    def flow(tau):
        key = round(tau, 15)
        if key not in flows:
            P = np.eye(J.shape[0])
            P[:nz, :nz] = sla.expm(F * tau)
            flows[key] = P
        return flows[key]

    events = {}
    for i, b in enumerate(loop.road.breakpoints):
        k = int(math.floor(b / T + 1e-9))
        if 0 <= k < N:
            events.setdefault(k, []).append((max(b - k * T, 0.0), i))
    n = J.shape[0]
    M = flow(T) @ J
    pre, special = np.empty((N, n)), {}
    Y = np.zeros(n)
    for k in range(N):
        pre[k] = Y
        if k not in events:
            Y = M @ Y
            continue
        Y, t0, pieces = J @ Y, 0.0, []     # a sample with road events inside its interval
        for tb, i in sorted(events[k]):
            if tb > t0 + 1e-15:
                pieces.append((Y[:nz].copy(), tb - t0))
                Y = flow(tb - t0) @ Y
            Y[loop.ie] = loop.e_start if i == 0 else 0.0
            t0 = tb
        first = pieces[0][0] if pieces else Y[:nz].copy()
        pieces.append((Y[:nz].copy(), T - t0))
        special[k] = (first, pieces)
        Y = flow(T - t0) @ Y
    if not np.all(np.isfinite(pre)) or np.max(np.abs(pre), initial=0.0) > 1e12:
        raise ExportRefused("the exported controller's loop diverged on the bump: nothing exported",
                            mismatch=True)
    post = pre @ J.T[:, :nz] if N else np.zeros((0, nz))
    regular = np.ones(N, dtype=bool)
    regular[list(special)] = False
    sums = {T: post[regular].T @ post[regular]}
    for k, (first, pieces) in special.items():
        post[k] = first
        for z, tau in pieces:
            key = T if abs(tau - T) < 1e-12 * T else tau
            sums[key] = sums.get(key, 0.0) + np.outer(z, z)
    post = post[::max(1, int(round(options.dt / T)))]
    # sum over pieces of int c e^{Fs} z z' e^{F's} c' ds = c (int e^{Fs} Q e^{F's} ds) c'
    G = sum(_gramian(F.T, Q, tau) for tau, Q in sums.items() if tau > 1e-15)
    S = post @ loop.perf_flow.T
    sig = {name: S[:, i] for i, name in enumerate(PERF_SIGNALS)}
    ints = {name: float(c @ G @ c) for name, c in zip(PERF_SIGNALS, loop.perf_flow)}
    t_end = N * T
    peak = lambda a: float(np.max(np.abs(a)))  # noqa: E731
    return {"acc_rms": rms(ints["acc"], t_end), "susp_travel_peak": peak(sig["travel"]),
            "force_peak": peak(sig["force"]), "tire_load_rms": rms(ints["tire_load"], t_end),
            "force_rms": rms(ints["force"], t_end), "acc_peak": peak(sig["acc"])}
