"""A virtual ECU for skyloop's FMU tests, built into an FMI 3.0 co-simulation
FMU by pythonfmu3 (a tool that is not skyloop). Its law is simple enough to
compute again from the recorded sensor frames (ecu_check.py):

    current_fl_a = clip(1.2 + gain * accel_fl_mps2 + 3 * p_radps)
    current_fr_a = clip(1.2 + gain * accel_fr_mps2 - 3 * p_radps)
    current_rl_a = clip(1.2 + gain * accel_rl_mps2 + 0.5 * accel_rr_mps2)
    current_rr_a = clip(1.2 + gain * accel_rr_mps2) while `valid`, else 0.1

with clip to [0, 2.5] A. `p_radps` is the roll rate under another name;
`gain` is 0.25 unless a start value sets it. `fail_after_s`, when positive,
makes a step after that time return an error."""

from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability

ACCELS = ["accel_fl_mps2", "accel_fr_mps2", "accel_rl_mps2", "accel_rr_mps2"]
CURRENTS = ["current_fl_a", "current_fr_a", "current_rl_a", "current_rr_a"]


class Ecu(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "skyloop test ECU"
        self.time = 0.0
        self.gain = 0.25
        self.fail_after_s = -1.0
        self.p_radps = 0.0
        self.valid = True
        for name in ACCELS:
            setattr(self, name, 0.0)
        for name in CURRENTS:
            setattr(self, name, 1.2)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous))
        for name in ["gain", "fail_after_s"]:
            self.register_variable(Float64(name, causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable))
        for name in ACCELS + ["p_radps"]:
            self.register_variable(Float64(name, causality=Fmi3Causality.input, variability=Fmi3Variability.continuous))
        self.register_variable(Boolean("valid", causality=Fmi3Causality.input, variability=Fmi3Variability.discrete))
        for name in CURRENTS:
            self.register_variable(Float64(name, causality=Fmi3Causality.output, variability=Fmi3Variability.continuous))

    def do_step(self, current_time, step_size):
        if 0.0 < self.fail_after_s < current_time:
            return False

        def clip(a):
            return min(2.5, max(0.0, a))

        g, p = self.gain, 3.0 * self.p_radps
        self.current_fl_a = clip(1.2 + g * self.accel_fl_mps2 + p)
        self.current_fr_a = clip(1.2 + g * self.accel_fr_mps2 - p)
        self.current_rl_a = clip(1.2 + g * self.accel_rl_mps2 + 0.5 * self.accel_rr_mps2)
        self.current_rr_a = clip(1.2 + g * self.accel_rr_mps2) if self.valid else 0.1
        return True
