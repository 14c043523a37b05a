"""`dobtune export` (docs/export.md): the exported controller against independent references.

(a) python-control: the exported StateSpace closed with the ZOH-discretised car (scipy's
    cont2discrete, exact between samples) and the delay has the poles of the tool's sampled loop.
(b) an independent sampled-data simulation written here (car, actuator and bump road exact
    between samples by the matrix exponential, Simpson's rule between samples for the RMS) of the
    exported matrices reproduces ``check.acc_rms`` (the issue's acceptance: within 1%; held to 1e-6).
(c) the MAT file loads back with scipy.io.loadmat to the same matrices.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.io
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment
from scipy.signal import cont2discrete

from dobtune.analysis.export import EXPORT_FORMAT, ExportRefused, export_controller, linear_part
from dobtune.analysis.implementation import Actuator, Implementation, ImplementedLoop, Sensors, preset
from dobtune.cli.main import main
from dobtune.model.design import Design, FamilyGains, Gains
from dobtune.model.designfile import DesignFile
from dobtune.model.vehicle import Vehicle

control = pytest.importorskip("control")

CAR = Vehicle()
#: the dobc design of `dobtune tune --implementation typical` (default problem, seed 0; docs/export.md)
TYPICAL_TUNED = Gains((0.4999999966517903, 0.4999999963297982, 34.08560332691363, 177.80095088256016),
                      (13.658413142530181, 0.9999999973900966), (999.9999746472242, 16.123817809454234))
FULL_5K = Implementation(name="full 5 kHz", rate_hz=5000.0, delay_samples=1, actuator=Actuator(bandwidth_hz=30.0))
MEASURED = Implementation(name="measured force", rate_hz=1000.0, delay_samples=2,
                          actuator=Actuator(bandwidth_hz=30.0, observer_force="measured"),
                          sensors=Sensors(set="practical"))
CASES = {
    "dobc typical-tuned on typical": (Design(CAR, "dobc", "scaled"), TYPICAL_TUNED, preset("typical")),
    "dobc on full sensors at 5 kHz": (Design(CAR, "dobc", "scaled"), TYPICAL_TUNED, FULL_5K),
    "dobc with levelling, measured force, 2 samples": (Design(CAR, "dobc", "scaled", levelling=1.0),
                                                       Gains((5, 5, 5, 5), (20, 20), (1, 1)), MEASURED),
    "skyhook on typical": (Design(CAR, "skyhook", "physical", parametrised=True),
                           FamilyGains("skyhook", (("c_sky", 2000.0),)), preset("typical")),
}


@pytest.fixture(scope="module")
def exports():
    return {k: export_controller(d, g, impl) for k, (d, g, impl) in CASES.items()}


def _car(vehicle, bandwidth_hz, signals):
    """The car with its first-order actuator in absolute coordinates, x = [xs, xw, vs, vw, f,
    a, c, s] with the bump road r = a - c (a, c, s its exosystem): (F, G, Cm) with x' = F x + G v
    (v the held command) and the measured signals Cm x, written from the parameters."""
    Mb, Mus, Ka, Kt, Ca = vehicle.Mb, vehicle.Mus, vehicle.Ka, vehicle.Kt, vehicle.Ca
    w_act, w_road = 2 * math.pi * bandwidth_hz, 2 * math.pi / 0.25
    F = np.zeros((8, 8))
    F[0, 2] = F[1, 3] = 1.0
    susp = np.array([-Ka, Ka, -Ca, Ca, 1.0, 0, 0, 0])         # suspension + actuator force on the body
    F[2] = susp / Mb
    F[3] = (-susp + Kt * np.array([0, -1, 0, 0, 0, 1, -1, 0])) / Mus
    F[4, 4] = -w_act
    F[6, 7], F[7, 6] = -w_road, w_road
    G = np.zeros(8)
    G[4] = w_act
    rows = {"body_acc": F[2], "wheel_acc": F[3], "deflection": np.eye(8)[0] - np.eye(8)[1],
            "body": np.eye(8)[0], "wheel": np.eye(8)[1], "body_vel": np.eye(8)[2], "wheel_vel": np.eye(8)[3],
            "force": np.eye(8)[4]}
    return F, G, np.array([rows[s] for s in signals])


def _names(ctrl):
    return [i["name"] for i in ctrl.inputs]


@pytest.mark.parametrize("case", list(CASES))
def test_python_control_loop_has_the_tool_poles(exports, case):
    """The exported StateSpace in positive feedback with the ZOH car (cont2discrete) and the
    delay z^-D has the nonzero poles of ImplementedLoop's loop matrix. The zero poles (held
    values, the duplicated delay line) differ in number and are ill-conditioned, so poles below
    1e-4 in modulus are left out. Measured agreement is 3e-13 or better; the tolerance 1e-6 is
    that of a double pole (the leaky integrators'), sensitive as the square root of rounding."""
    design, gains, impl = CASES[case]
    ctrl = exports[case]
    T = 1.0 / ctrl.rate_hz
    F, G, Cm = _car(CAR, impl.actuator.bandwidth_hz, _names(ctrl))
    Ad, Bd, Cd, Dd, _ = cont2discrete((F[:5, :5], G[:5, None], Cm[:, :5], np.zeros((len(Cm), 1))), T, "zoh")
    car = control.ss(Ad, Bd, Cd, Dd, T)
    nd = ctrl.delay_samples
    delay = control.ss(np.eye(nd, k=-1), np.eye(nd)[:, :1], np.eye(nd)[-1:], [[0.0]], T) if nd else 1
    k = control.ss(ctrl.A, ctrl.B, ctrl.C, ctrl.D, T) if ctrl.A.size else control.ss([], [], [], ctrl.D, T)
    loop = control.feedback(car * delay, k, sign=+1)
    mine = np.array([p for p in control.poles(loop) if abs(p) > 1e-4])
    ref = np.linalg.eigvals(ImplementedLoop(design, gains, linear_part(impl)).loop_matrix())
    ref = ref[np.abs(ref) > 1e-4]
    assert len(mine) == len(ref)
    rows, cols = linear_sum_assignment(np.abs(mine[:, None] - ref[None, :]))
    assert np.max(np.abs(mine[rows] - ref[cols])) < 1e-6
    assert np.max(np.abs(ref)) < 1.0  # a stable loop, as the check requires


def _independent_run(ctrl, bandwidth_hz, t_end=3.0, substeps=10):
    """Acc RMS of the exported law on the car, written here: the car, its actuator and the bump
    road flow exactly between samples (matrix exponential of [x; v], v the held command), y is
    sampled at each sample, u[k] = C x[k] + D y[k] is applied from sample k + delay_samples, and
    the RMS integral is Simpson's rule on ``substeps`` sub-intervals of each sample."""
    T = 1.0 / ctrl.rate_hz
    F, G, Cm = _car(CAR, bandwidth_hz, _names(ctrl))
    Fv = np.zeros((9, 9))
    Fv[:8, :8], Fv[:8, 8] = F, G
    E = sla.expm(Fv * T / substeps)
    acc = np.append(F[2], 0.0)
    N = int(round(t_end / T))
    k_on, k_off = int(round(0.5 / T)), int(round(0.75 / T))
    x, xc = np.zeros(9), np.zeros(ctrl.A.shape[0])
    line = [0.0] * ctrl.delay_samples
    weights = np.array([1] + [4 if i % 2 else 2 for i in range(1, substeps)] + [1]) * (T / substeps / 3)
    total = 0.0
    for k in range(N):
        if k == k_on:
            x[5:8] = [0.025, 0.025, 0.0]               # r = 0.025*(1 - cos(8 pi (t - 0.5)))
        if k == k_off:
            x[5:8] = 0.0
        y = Cm @ x[:8]
        u = float((ctrl.C @ xc + ctrl.D @ y)[0]) if ctrl.A.size else float(ctrl.D @ y)
        xc = ctrl.A @ xc + ctrl.B @ y
        line.append(u)
        x[8] = line.pop(0)
        vals = np.empty(substeps + 1)
        for j in range(substeps + 1):
            vals[j] = acc @ x
            if j < substeps:
                x = E @ x
        total += weights @ vals ** 2
    return math.sqrt(total / (N * T))


@pytest.mark.parametrize("case", ["dobc typical-tuned on typical", "dobc on full sensors at 5 kHz",
                                  "skyhook on typical", "dobc with levelling, measured force, 2 samples"])
def test_independent_simulation_reproduces_the_check(exports, case):
    """The issue's acceptance is 1% of check.acc_rms. The two differ only by Simpson's rule
    (error O((T/substeps)^4), measured about 1e-9 relative) and rounding, so 1e-6 is held,
    which also holds the acceptance."""
    ctrl = exports[case]
    _, _, impl = CASES[case]
    substeps = 10 if ctrl.rate_hz <= 1000 else 2
    mine = _independent_run(ctrl, impl.actuator.bandwidth_hz, substeps=substeps)
    assert mine == pytest.approx(ctrl.check["acc_rms"], rel=1e-6)
    assert ctrl.check["relative_difference"] <= 1e-6
    for k in ("acc_rms", "susp_travel_peak", "force_peak"):
        assert ctrl.check[k] == pytest.approx(ctrl.check["implementation_model"][k], rel=1e-6)


def test_json_contract_and_mat_round_trip(tmp_path, capsys):
    """The CLI on a design file: the JSON keys of the contract, the inputs named and ordered as
    the implementation's sensors, and the MAT file's matrices equal to the JSON's."""
    df = DesignFile.from_design(*CASES["dobc typical-tuned on typical"][:2])
    path = tmp_path / "d.json"
    path.write_text(json.dumps(df.to_dict()))
    out_json, out_mat = tmp_path / "c.json", tmp_path / "c.mat"
    assert main(["export", "--design", str(path), "--implementation", "typical", "--out", str(out_json)]) == 0
    assert main(["export", "--design", str(path), "--implementation", "typical", "--format", "mat",
                 "--out", str(out_mat)]) == 0
    doc = json.loads(out_json.read_text())
    assert doc["format"] == EXPORT_FORMAT and doc["rate_hz"] == 1000.0 and doc["delay_samples"] == 1
    assert [i["name"] for i in doc["inputs"]] == ["body_acc", "wheel_acc", "deflection"]
    assert [i["unit"] for i in doc["inputs"]] == ["m/s^2", "m/s^2", "m"]
    assert doc["output"] == {"name": "force_command", "unit": "N", "sign": "+ pushes the body up and the wheel down"}
    assert doc["saturation"] == 2500.0 and doc["implementation"]["name"] == "typical"
    assert doc["design"]["gains"]["c3"] == TYPICAL_TUNED.c[2]
    for k in ("acc_rms", "susp_travel_peak", "force_peak"):
        assert doc["check"][k] == pytest.approx(doc["check"]["implementation_model"][k], rel=1e-6)
    mat = scipy.io.loadmat(str(out_mat))
    n = len(doc["A"])
    for k in ("A", "B", "C", "D"):
        assert np.array_equal(mat[k], np.array(doc[k]).reshape(mat[k].shape)), k
    assert mat["A"].shape == (n, n) and mat["B"].shape == (n, 3) and mat["D"].shape == (1, 3)
    assert mat["Ts"].item() == 1e-3 and mat["delay_samples"].item() == 1.0
    assert [str(s[0]) for s in mat["input_names"].ravel()] == ["body_acc", "wheel_acc", "deflection"]


def test_refusals(tmp_path, capsys):
    """A continuous-time implementation is bad input (exit 2); an unstable loop exports nothing
    (exit 3, no file)."""
    assert main(["export", "--implementation", "ideal"]) == 2
    assert "rate_hz" in capsys.readouterr().err
    out = tmp_path / "c.json"
    # the paper's gains through `typical`: unstable (docs/design.md section 8)
    assert main(["export", "--implementation", "typical", "--out", str(out)]) == 3
    assert "unstable" in capsys.readouterr().err and not out.exists()
    with pytest.raises(ExportRefused):
        export_controller(Design(CAR, "dobc", "physical"), Gains(), preset("typical"))
