"""A plant FMU for skyloop's tests, built by pythonfmu3: a body bouncing at
1.5 Hz whatever the currents, giving only the four corner accelerations and
the heave acceleration. skyloop's sensor model samples the channels it has;
the ride figures made of signals it lacks are absent from the summary."""

import math

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability

CURRENTS = ["current_fl_a", "current_fr_a", "current_rl_a", "current_rr_a"]
ACCELS = ["accel_fl_mps2", "accel_fr_mps2", "accel_rl_mps2", "accel_rr_mps2"]


class Bounce(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.amplitude_mps2 = 1.0
        self.heave_accel_mps2 = 0.0
        for name in CURRENTS:
            setattr(self, name, 0.3)
        for name in ACCELS:
            setattr(self, name, 0.0)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous))
        self.register_variable(Float64("amplitude_mps2", causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable))
        for name in CURRENTS:
            self.register_variable(Float64(name, causality=Fmi3Causality.input, variability=Fmi3Variability.continuous))
        for name in ACCELS + ["heave_accel_mps2"]:
            self.register_variable(Float64(name, causality=Fmi3Causality.output, variability=Fmi3Variability.continuous))

    def do_step(self, current_time, step_size):
        t = current_time + step_size
        a = self.amplitude_mps2 * math.sin(2 * math.pi * 1.5 * t)
        self.heave_accel_mps2 = a
        for name in ACCELS:
            setattr(self, name, a)
        return True
