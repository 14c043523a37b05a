"""The implementation model: how a design runs on a car (sampling, delay, actuator, sensors, noise and model error).
May import: sim, model and the base modules (the analysis layer); never yaml, matplotlib or argparse.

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
  sample interval when they fall inside one). Any other road enters as an input held linearly
  between knots, m per sample, and is integrated exactly for that hold (:mod:`.roadinput`). The
  integrals behind the RMS metrics are exact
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

Modules by job: :mod:`.spec` (what an implementation is, the presets), :mod:`.blocks` (the plant
and controller blocks, Van Loan), :mod:`.loop` (:class:`ImplementedLoop`, the assembly),
:mod:`.simulation` (the loop on its road, the bump's sampled recurrence), :mod:`.roadinput` (any
other road, held linearly between knots), :mod:`.margins`, :mod:`.noise`,
:mod:`.ladder` (:func:`assess` and the rungs of `dobtune assess`), :mod:`.stationary` (the
exact stationary metrics on a random road's PSD, with the noise). This package re-exports
their public names.
"""
from __future__ import annotations

from dobtune.analysis.implementation.blocks import PERF_SIGNALS, ControllerBlock, PlantBlock, van_loan
from dobtune.analysis.implementation.ladder import Rung, assess, assess_ladder, ladder, noise_levels
from dobtune.analysis.implementation.loop import MARGINAL, ImplementedLoop, idle_modes
from dobtune.analysis.implementation.noise import KRONECKER_MAX
from dobtune.analysis.implementation.simulation import (BLOCK, ImplementedRun, bump_events, same_length,
                                                        sample_recurrence, split_sample)
from dobtune.analysis.implementation.stationary import STATIONARY_SIGNALS, stationary_expressions, stationary_metrics
from dobtune.analysis.implementation.spec import (ANCHORS, OBSERVER_FORCES, PRESETS, SENSOR_SETS, SENSOR_SIGNALS,
                                                  TYPICAL_NOISE, Actuator, Implementation, Sensors, preset)

__all__ = ["ANCHORS", "BLOCK", "KRONECKER_MAX", "MARGINAL", "OBSERVER_FORCES", "PERF_SIGNALS", "PRESETS",
           "SENSOR_SETS", "SENSOR_SIGNALS", "STATIONARY_SIGNALS", "TYPICAL_NOISE", "Actuator", "ControllerBlock", "Implementation",
           "ImplementedLoop", "ImplementedRun", "PlantBlock", "Rung", "Sensors", "assess", "assess_ladder",
           "bump_events", "idle_modes", "ladder", "noise_levels", "preset", "same_length", "sample_recurrence", "split_sample", "stationary_expressions",
           "stationary_metrics", "van_loan"]
