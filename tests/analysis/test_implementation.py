"""The implementation model (issue 13): exact sampled-data simulation, stability, margins, noise.

References: the project's CVODES closed loop (continuous control); an independent sampled-data
loop written here from CVODES between samples, observer.py's observer and the design's law;
python-control's stability margins; long simulations for stability and noise.
"""
import json
import math

import casadi as ca
import numpy as np
import pytest

from dobtune import _casadi
from dobtune.cli import main
from dobtune.model.design import Design, Gains
from dobtune.errors import InputError
from dobtune.analysis.implementation import (Actuator, Implementation, ImplementedLoop, PRESETS, Sensors,
                                    ladder, noise_levels)
from dobtune.sim.metrics import compute_metrics
from dobtune.model.observer import Observer
from dobtune.model.road import Bump
from dobtune.sim.simulate import ClosedLoop, SimOptions
from dobtune.model.vehicle import Vehicle

CAR = Vehicle()
MODERATE = ("dobc", "scaled", Gains((10.0,) * 4, (200.0, 200.0), (10.0, 10.0)))
DEFAULT_TUNED = ("dobc", "scaled", Gains((0.5,) * 4, (33.88, 2829.0), (0.2181, 54.64)))
BACKSTEPPING_TUNED = ("backstepping", "physical", Gains((142.6,) * 4))
README_EPS1 = ("dobc", "scaled", Gains((40.0,) * 4, (200.0, 200.0), (1.0, 1.0)))
PEAKS = ("acc_peak", "body_travel_peak", "susp_travel_peak", "wheel_travel_peak", "force_peak")


def _design(spec):
    controller, coords, gains = spec
    return Design(CAR, controller, coords), gains


def _rel(a, b):
    return abs(a - b) / abs(b)


@pytest.mark.parametrize("spec", [MODERATE, DEFAULT_TUNED, README_EPS1])
def test_continuous_implementation_is_the_cvodes_loop(spec):
    """rate_hz None, ideal parts: the exact LTI solution equals the project's CVODES result (the
    eps = 1 design has a loop crossover of 4.6e4 rad/s: the integrals' Van Loan exponential must
    stay well conditioned)."""
    d, g = _design(spec)
    ref = compute_metrics(ClosedLoop(d).simulate(g))
    got = ImplementedLoop(d, g, Implementation()).simulate().metrics()
    for k in ref:
        assert _rel(got[k], ref[k]) < 2e-6, k


def test_50khz_without_delay_reproduces_the_continuous_loop():
    d, g = _design(MODERATE)
    ref = compute_metrics(ClosedLoop(d).simulate(g))
    got = ImplementedLoop(d, g, Implementation(rate_hz=50000.0)).simulate().metrics()
    for k in ("acc_rms",) + PEAKS:
        assert _rel(got[k], ref[k]) < 1e-3, k


class _Reference:
    """A sampled-data loop written independently: CVODES integrates the car between samples with
    the held force (and records the squared signals' integrals), observer.py's Observer and the
    design's law run at the samples, p advanced exactly for inputs held over the sample."""

    def __init__(self, design, gains, rate, delay, road):
        self.d, self.g, self.T, self.D, self.road = design, gains, 1.0 / rate, delay, road
        car = design.vehicle
        y, t = ca.SX.sym("y", 4), ca.SX.sym("t")
        u, tk = ca.SX.sym("u"), ca.SX.sym("tk")
        r = road.expression(tk + t)
        out = car.outputs(y, u, r)
        dae = {"x": y, "p": ca.vertcat(u, tk), "t": t, "ode": car.dynamics(y, u, ca.vertcat(r, r)),
               "quad": ca.vertcat(out["acc"] ** 2, u ** 2, out["tire_load"] ** 2)}
        self.F = _casadi.integrator("ref", dae, 0.0, [self.T], reltol=1e-11, abstol=1e-13)
        self.obs = Observer(car) if design.uses_observer else None
        self.out = ca.Function("out", [y, u, tk], [ca.vertcat(out["acc"], out["body"], out["travel"],
                                                             out["wheel"])])

    def run(self, n, y0=None, renormalize=False):
        """n samples from y0 (rest by default): (y after each sample [n, 4], signals [n, 4],
        forces [n], integrals). With ``renormalize`` (flat road only: the loop is then linear)
        the whole state is divided by its norm after each sample and the first output is instead
        the cumulative log of the state's norm."""
        lam = np.array(self.g.lam)
        th = self.g.vector()
        y = np.zeros(4) if y0 is None else np.array(y0, dtype=float)
        p = np.zeros(2)
        buf = [0.0] * self.D
        q = np.zeros(3)
        ys, sig, forces = [], [], []
        for k in range(n):
            dh = np.array(self.obs.estimate(y, p, lam)).ravel() if self.obs else np.zeros(2)
            u = float(self.d.law(y, dh, th))
            buf.append(u)
            h = buf.pop(0)
            if self.obs:
                a = np.exp(-lam * self.T)
                v = np.array(self.obs.dynamics(y, p, h, lam)).ravel() + lam * p
                p = a * p + (1 - a) / lam * v
            sig.append(np.array(self.out(y, h, k * self.T)).ravel())
            forces.append(h)
            res = self.F(x0=y, p=[h, k * self.T])
            y = np.array(res["xf"]).ravel()
            q += np.array(res["qf"]).ravel()
            if renormalize:
                s = np.linalg.norm(np.concatenate([y, p, buf]))
                y, p, buf = y / s, p / s, [b / s for b in buf]
                ys.append((ys[-1] if ys else 0.0) + math.log(s))
            else:
                ys.append(y)
        return np.array(ys), np.array(sig), np.array(forces), q


def test_exact_sampled_simulation_equals_cvodes_between_samples():
    """1 kHz, one sample of delay: the matrix-exponential loop against the independent one."""
    d, g = _design(MODERATE)
    road, T_end = Bump(), 0.8
    ref = _Reference(d, g, 1000.0, 1, road)
    _, sig, forces, q = ref.run(800)
    run = ImplementedLoop(d, g, Implementation(rate_hz=1000.0, delay_samples=1)).simulate(
        SimOptions(t_end=T_end, dt=1e-3))
    assert _rel(math.sqrt(run.integrals["acc"] / T_end), math.sqrt(q[0] / T_end)) < 1e-6
    assert _rel(math.sqrt(run.integrals["force"] / T_end), math.sqrt(q[1] / T_end)) < 1e-6
    assert _rel(math.sqrt(run.integrals["tire_load"] / T_end), math.sqrt(q[2] / T_end)) < 1e-6
    assert _rel(np.max(np.abs(run.signals["acc"])), np.max(np.abs(sig[:, 0]))) < 1e-6
    assert _rel(np.max(np.abs(run.signals["force"])), np.max(np.abs(forces))) < 1e-6


@pytest.mark.parametrize("spec,rate,delay,n", [
    (BACKSTEPPING_TUNED, 500.0, 0, 400), (BACKSTEPPING_TUNED, 500.0, 1, 400),
    (BACKSTEPPING_TUNED, 1000.0, 1, 400), (DEFAULT_TUNED, 5000.0, 1, 400)])
def test_spectral_radius_is_the_growth_of_a_long_simulation(spec, rate, delay, n):
    """The independent loop from an offset at rest on a flat road: its state grows or decays per
    sample at the spectral radius (to 5% of log radius), so it diverges exactly when radius > 1."""
    d, g = _design(spec)
    rho = ImplementedLoop(d, g, Implementation(rate_hz=rate, delay_samples=delay)).spectral_radius()
    logn, *_ = _Reference(d, g, rate, delay, Bump(height=0.0)).run(n, y0=[0.01, 0.0, 0.001, 0.0],
                                                                     renormalize=True)
    k = np.arange(n)
    tail = k >= n // 2
    slope = np.polyfit(k[tail], logn[tail], 1)[0]
    assert abs(slope - math.log(rho)) < 0.05 * abs(math.log(rho))
    assert (logn[-1] > logn[0]) == (rho > 1)


def test_margins_match_python_control():
    """Our margins against python-control's stability_margins of its own frequency response of
    the same state-space loop (an FRD on 3000 frequencies). Its polynomial method is not used:
    for these discrete loops it is ill-conditioned (at 1 kHz with a delay it reports a phase
    crossover at 63 rad/s where its own frequency response has a phase of -143 degrees)."""
    control = pytest.importorskip("control")
    d, g = _design(MODERATE)
    for impl in (Implementation(actuator=Actuator(bandwidth_hz=30.0)),
                 Implementation(rate_hz=1000.0, delay_samples=1),
                 Implementation(rate_hz=1000.0, delay_samples=1, actuator=Actuator(bandwidth_hz=100.0),
                                sensors=Sensors(set="practical"))):
        loop = ImplementedLoop(d, g, impl)
        A, B, C, D = loop.open_loop
        sys = control.ss(A, B.reshape(-1, 1), -C.reshape(1, -1), -D, loop.T if loop.sampled else 0)
        top = math.pi / loop.T * (1 - 1e-9) if loop.sampled else 1e5
        gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(sys, np.logspace(-1, math.log10(top), 3000)))
        m = loop.margins()
        assert _rel(m["phase_margin"], pm) < 1e-4
        assert _rel(m["gain_crossovers"][int(np.argmin(np.abs(m["phase_margins"])))], wgc) < 1e-4
        assert _rel(m["gain_margin"], gm) < 1e-4
        # closing the loop the python-control way gives the same stability verdict
        poles = control.feedback(sys, 1).poles()
        stable = np.all(np.abs(poles) < 1 - 1e-9) if loop.sampled else np.all(poles.real < -1e-6)
        assert stable == loop.stable()


def test_noise_force_rms_matches_a_long_simulation():
    """Lyapunov's stationary force RMS against 20 s of noise on a flat road (statistical, 10%)."""
    d, g = _design(MODERATE)
    impl = Implementation(rate_hz=1000.0, sensors=Sensors(noise=noise_levels(CAR, 0.01), seed=3))
    loop = ImplementedLoop(d, g, impl, road=Bump(height=0.0))
    run = loop.simulate(SimOptions(t_end=20.0, dt=1e-3))
    sim = math.sqrt(np.mean(run.signals["force"][2000:] ** 2))
    assert _rel(loop.noise_force_rms(), sim) < 0.1


def _verdicts(spec, names):
    d, g = _design(spec)
    rungs = {r.name: r for r in ladder(CAR)}
    return {n: ImplementedLoop(d, g, rungs[n]).stable() for n in names}


SAMPLED = ["5 kHz", "5 kHz, 1 sample delay", "1 kHz", "1 kHz, 1 sample delay", "0.5 kHz",
           "0.5 kHz, 1 sample delay"]


def test_ladder_default_tuning():
    v = _verdicts(DEFAULT_TUNED, ["ideal", "5 kHz", "1 kHz", "5 kHz, 1 sample delay",
                                  "actuator 100 Hz (commanded force)", "actuator 30 Hz (commanded force)",
                                  "actuator 10 Hz (commanded force)", "actuator 100 Hz (measured force)",
                                  "actuator 30 Hz (measured force)", "body mass +20%"])
    assert v == {"ideal": True, "5 kHz": True, "1 kHz": False, "5 kHz, 1 sample delay": False,
                 "actuator 100 Hz (commanded force)": False, "actuator 30 Hz (commanded force)": False,
                 "actuator 10 Hz (commanded force)": False, "actuator 100 Hz (measured force)": True,
                 "actuator 30 Hz (measured force)": False, "body mass +20%": False}
    d, g = _design(DEFAULT_TUNED)
    noise = next(r for r in ladder(CAR) if r.name == "noise 1%")
    assert ImplementedLoop(d, g, noise).noise_force_rms() > 1e4  # tens of kN and more


def test_ladder_tuned_backstepping_and_readme_design():
    v = _verdicts(BACKSTEPPING_TUNED, ["ideal", "actuator 100 Hz (commanded force)",
                                       "actuator 30 Hz (commanded force)"])
    assert v == {"ideal": True, "actuator 100 Hz (commanded force)": True,
                 "actuator 30 Hz (commanded force)": False}
    v = _verdicts(README_EPS1, ["ideal"] + SAMPLED)
    assert v == {"ideal": True, **{n: False for n in SAMPLED}}


def test_ladder_moderate_design():
    names = ["ideal", "1 kHz", "5 kHz, 1 sample delay", "actuator 100 Hz (commanded force)",
             "actuator 30 Hz (commanded force)", "actuator 30 Hz (measured force)", "body mass +20%",
             "noise 1%"] + SAMPLED
    assert all(_verdicts(MODERATE, names).values())
    d, g = _design(MODERATE)
    noise = next(r for r in ladder(CAR) if r.name == "noise 1%")
    # noise alone does not destabilise it, but its force peak on the bump breaks 2.5 kN
    assert ImplementedLoop(d, g, noise).simulate().metrics()["force_peak"] > 2500.0


def test_practical_sensors_leave_a_pole_at_the_origin_when_y1_leaks_to_zero():
    """With accelerometers and deflection only and y1's leak pulling it to zero (anchor 'zero'),
    the dobc loop has a pole at 0 (the body height is unobservable and the disturbance observer
    explains it as road height): its eigenvector holds the wheel at rest, the body raised, the
    spring's force Ka*y3 supplied by the controller."""
    d, g = _design(MODERATE)
    loop = ImplementedLoop(d, g, Implementation(sensors=Sensors(set="practical", anchor="zero")))
    lam, V = np.linalg.eig(loop.loop_matrix())
    i = int(np.argmin(np.abs(lam)))
    assert abs(lam[i]) < 1e-6
    v = np.real(V[:, i] / V[0, i])
    xw = (v[0] - CAR.Mb * v[2]) / (CAR.Mb + CAR.Mus)
    assert abs(xw) < 1e-9 * abs(v[0]) and abs(v[1]) < 1e-9 and abs(v[3]) < 1e-9
    assert not loop.stable()


def test_road_anchor_removes_the_pole_at_the_origin():
    """Anchoring y1's leak to the road-relative y1 the accelerometers imply (the default): the mode
    above now has zero tire load and a raised body, which y1_road = -(m/Kt)*(Mb*a_b + Mus*a_w) +
    Mb*y3 sees; every pole is then left of -0.1 1/s. Reference: the mode's tire load is exactly
    zero, so y1_road equals the true y1 = Mb*y3 there (checked on the eigenvector above)."""
    d, g = _design(MODERATE)
    loop = ImplementedLoop(d, g, Implementation(sensors=Sensors(set="practical")))
    assert loop.stable() and loop.max_real_pole() < -0.1
    zero = ImplementedLoop(d, g, Implementation(sensors=Sensors(set="practical", anchor="zero")))
    lam, V = np.linalg.eig(zero.loop_matrix())
    v = np.real(V[:, int(np.argmin(np.abs(lam)))])
    # measurements of the mode (accelerations 0, deflection v[2]): y1_road = Mb*y3 = true y1
    m = zero.plant_matrices.M[:, :4] @ v[:4]
    y1_road = -(CAR.Mb + CAR.Mus) / CAR.Kt * (CAR.Mb * m[0] + CAR.Mus * m[1]) + CAR.Mb * m[2]
    assert abs(y1_road - v[0]) < 1e-9 * abs(v[0])


def test_saturation_bounds_the_force():
    d, g = _design(MODERATE)
    impl = Implementation(rate_hz=1000.0, actuator=Actuator(saturation=800.0, rate_limit=2e5))
    run = ImplementedLoop(d, g, impl).simulate()
    f = run.signals["force"]
    assert np.max(np.abs(f)) <= 800.0 + 1e-9
    assert np.max(np.abs(np.diff(f))) <= 2e5 * 1e-3 + 1e-6


def test_bad_implementation_input():
    with pytest.raises(InputError, match="implementation.actuator.bandwith_hz"):
        Implementation.from_mapping({"actuator": {"bandwith_hz": 30}})
    with pytest.raises(InputError, match="rate_hz"):
        Implementation(delay_samples=1)
    with pytest.raises(InputError, match="sensors.noise.y9"):
        Implementation.from_mapping({"rate_hz": 1000, "sensors": {"noise": {"y9": {"rms": 1}}}})
    with pytest.raises(InputError, match="delay_samples"):
        Implementation.from_mapping({"rate_hz": 1000, "delay_samples": 0.5})


def test_cli_bad_implementation(capsys, tmp_path):
    assert main(["simulate", "--implementation", "nosuch"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dobtune: error: --implementation")
    f = tmp_path / "impl.yaml"
    f.write_text("implementation:\n  rate_hz: 1000\n  actuator: {bandwidth: 30}\n")
    assert main(["simulate", "--implementation", str(f)]) == 2
    err = capsys.readouterr().err
    assert "implementation.actuator.bandwidth" in err and str(f) in err


def test_cli_simulate_implementation_json(capsys, tmp_path):
    f = tmp_path / "impl.yaml"
    f.write_text("rate_hz: 1000\ndelay_samples: 1\nactuator: {bandwidth_hz: 100}\n")
    args = ["simulate", "--controller", "dobc", "--coordinates", "scaled", "--c", "10,10,10,10",
            "--epsilon", "10,10", "--implementation", str(f), "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)[0]["implementation"]
    d, g = _design(MODERATE)
    loop = ImplementedLoop(d, g, Implementation(rate_hz=1000.0, delay_samples=1,
                                                actuator=Actuator(bandwidth_hz=100.0)))
    assert out["spectral_radius"] == pytest.approx(loop.spectral_radius(), rel=1e-12)
    assert out["metrics"]["acc_rms"] == pytest.approx(loop.simulate().metrics()["acc_rms"], rel=1e-12)


def test_typical_preset_is_what_the_docs_say():
    t = PRESETS["typical"]
    assert (t.rate_hz, t.delay_samples, t.actuator.bandwidth_hz, t.actuator.saturation,
            t.actuator.observer_force, t.sensors.set) == (1000.0, 1, 30.0, 2500.0, "commanded", "practical")
    assert {s for s, *_ in t.sensors.noise} == {"body_acc", "wheel_acc", "deflection"}
