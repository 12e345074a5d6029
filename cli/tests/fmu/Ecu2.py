"""A virtual ECU for FMI 2.0, built by pythonfmu (the FMI 2.0 sibling of
pythonfmu3): the roll rate drives the left and right currents apart,

    current_fl_a = current_rl_a = clip(1 + 50 * roll_rate_radps)
    current_fr_a = current_rr_a = 2 - current_fl_a

with clip to [0, 2] A."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

CURRENTS = ["current_fl_a", "current_fr_a", "current_rl_a", "current_rr_a"]


class Ecu2(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.roll_rate_radps = 0.0
        for name in CURRENTS:
            setattr(self, name, 1.0)
        self.register_variable(Real("roll_rate_radps", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for name in CURRENTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        c = min(2.0, max(0.0, 1.0 + 50.0 * self.roll_rate_radps))
        self.current_fl_a = self.current_rl_a = c
        self.current_fr_a = self.current_rr_a = 2.0 - c
        return True
