"""The thesis's Kalman-filter tests (section 5.2, Tables 5.2-5.5, Figs. 5.3-5.5) as a reproducible experiment.

The thesis checked its multi-rate, delayed filter on "manually generated random sensor data": one true
signal, several sensors measuring it (H = I) with noise R at rates f_o, f_o/2, f_o/4 and delays 0, 5/f_o and
10/f_o, a random-walk model (A = I, B = 0, Q = 1e-2 I), and plots of sensor data, true value and filter
output. This package runs exactly that against :class:`igps_cli.estimation.filter.Estimator` -- the filter the
closed-loop runs use -- so the numbers here are a statement about the real code, not about a copy.

Time is integer steps ``k`` at the output rate f_o (t = k / f_o). Sensor i takes a reading every
``f_o / rate_i`` steps (an exact integer; other rates are refused) at k = 0, d_i, 2 d_i, ... and the reading
arrives ``delay_i`` steps later. The filter is fed in *arrival* order: at each step ``advance(k)``, then every
reading that arrives at k with the step it was taken at, then the output is read. That output, the "live"
estimate, is the headline: it is what a controller would get at step k. A second filter fed every reading
at the step it was taken (the "final" estimate, what the live filter's past becomes once everything has
arrived) shows what the delays cost; without delays both are identical to the last bit.

Determinism: the truth and every sensor draw from their own generator, spawned from the one seed with
``np.random.SeedSequence(seed).spawn(1 + n_sensors)``; a sensor's noise therefore does not depend on the other
sensors, on the delays, or on the process. (Changing a delay keeps every reading; the undelayed and delayed
thesis configs share their seed, and the delayed run's final estimate equals the undelayed live one.)

The log follows docs/DESIGN.md: ``/kf/true`` and ``/kf/estimate`` every step (stamp = log time), and one
``/kf/sensor_<i>`` per sensor (i = its index in ``sensors``, from 0), stamped when the reading was taken and
logged when it arrived; all sensor_msgs/msg/JointState with names ``x0, x1, ...``.

The parts: ``config`` (the kf-test file's model, its checks and loading), ``run`` (the simulation and its
results), ``report`` (summary.json, the log's metadata, kf.png).
"""

from igps_cli.experiments.kftest.config import (
    MAX_DIM,
    MAX_READINGS,
    MAX_STEPS,
    MAX_VALUES,
    Covariance,
    KfSensorConfig,
    KfTestConfig,
    RandomWalkSignal,
    SineSignal,
    TrueSignal,
    build_model,
    load_kf_test,
    to_yaml,
    validate_kf_test,
)
from igps_cli.experiments.kftest.report import kf_figure, plot, state_label, window_text
from igps_cli.experiments.kftest.run import KfSensorResult, KfTestResult, run_kf_test

__all__ = [
    "MAX_DIM",
    "MAX_READINGS",
    "MAX_STEPS",
    "MAX_VALUES",
    "Covariance",
    "KfSensorConfig",
    "KfSensorResult",
    "KfTestConfig",
    "KfTestResult",
    "RandomWalkSignal",
    "SineSignal",
    "TrueSignal",
    "build_model",
    "kf_figure",
    "load_kf_test",
    "plot",
    "run_kf_test",
    "state_label",
    "to_yaml",
    "validate_kf_test",
    "window_text",
]
