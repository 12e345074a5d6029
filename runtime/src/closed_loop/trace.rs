//! What every plant cycle leaves for the summary and the plots.

use skyloop_plant::vehicle::State;

/// What every cycle leaves for the summary and the plots.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Time (s).
    pub time_s: Vec<f64>,
    /// Body heave acceleration at the CG (m/s^2).
    pub heave_accel_mps2: Vec<f64>,
    /// Pitch acceleration (rad/s^2).
    pub pitch_accel_radps2: Vec<f64>,
    /// Roll acceleration (rad/s^2).
    pub roll_accel_radps2: Vec<f64>,
    /// Roll angle (rad).
    pub roll_rad: Vec<f64>,
    /// Yaw rate (rad/s).
    pub yaw_rate_radps: Vec<f64>,
    /// Tyre forces (N).
    pub tyre_force_n: Vec<[f64; 4]>,
    /// Suspension deflections (m).
    pub deflection_m: Vec<[f64; 4]>,
    /// Commands applied (A).
    pub current_a: Vec<[f64; 4]>,
    /// Cycles with the fail-safe engaged.
    pub failsafe_cycles: u64,
    /// Where the state went non-finite and the run stopped: cycle, field, value.
    pub non_finite: Option<(u64, &'static str, f64)>,
    /// The error a model (an FMU) returned, with its cycle: the run stopped there.
    pub model_error: Option<String>,
    /// The ride figures, summarised cycle by cycle as the run went.
    pub ride: crate::ride::Ride,
}

impl Trace {
    /// An empty trace with room for `n` cycles, so that pushing never allocates.
    pub fn with_capacity(n: usize) -> Self {
        Trace {
            time_s: Vec::with_capacity(n),
            heave_accel_mps2: Vec::with_capacity(n),
            pitch_accel_radps2: Vec::with_capacity(n),
            roll_accel_radps2: Vec::with_capacity(n),
            roll_rad: Vec::with_capacity(n),
            yaw_rate_radps: Vec::with_capacity(n),
            tyre_force_n: Vec::with_capacity(n),
            deflection_m: Vec::with_capacity(n),
            current_a: Vec::with_capacity(n),
            failsafe_cycles: 0,
            non_finite: None,
            model_error: None,
            ride: Default::default(),
        }
    }

    /// Appends one cycle; never allocates while within the capacity.
    #[inline]
    pub fn push(&mut self, s: &State, current_a: [f64; 4]) {
        self.time_s.push(s.time_s);
        self.heave_accel_mps2.push(s.out.heave_accel_mps2);
        self.pitch_accel_radps2.push(s.out.pitch_accel_radps2);
        self.roll_accel_radps2.push(s.out.roll_accel_radps2);
        self.roll_rad.push(s.roll_rad);
        self.yaw_rate_radps.push(s.yaw_rate_radps);
        self.tyre_force_n.push(s.out.tyre_force_n);
        self.deflection_m.push(s.out.deflection_m);
        self.current_a.push(current_a);
    }

    /// Writes every cycle as CSV (`trace.csv` of `skyloop simulate`): one row a
    /// cycle, time after the step, each number as Rust prints an f64 (it reads
    /// back to the same bits).
    pub fn write_csv(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        const CORNERS: [&str; 4] = ["fl", "fr", "rl", "rr"];
        let mut head = vec!["time_s".to_string(), "heave_accel_mps2".into(), "pitch_accel_radps2".into(), "roll_accel_radps2".into(), "roll_rad".into(), "yaw_rate_radps".into()];
        for (what, unit) in [("tyre_force", "n"), ("deflection", "m"), ("current", "a")] {
            head.extend(CORNERS.iter().map(|c| format!("{what}_{c}_{unit}")));
        }
        writeln!(w, "{}", head.join(","))?;
        for k in 0..self.time_s.len() {
            write!(w, "{:?},{:?},{:?},{:?},{:?},{:?}", self.time_s[k], self.heave_accel_mps2[k], self.pitch_accel_radps2[k], self.roll_accel_radps2[k], self.roll_rad[k], self.yaw_rate_radps[k])?;
            for v in self.tyre_force_n[k].iter().chain(&self.deflection_m[k]).chain(&self.current_a[k]) {
                write!(w, ",{v:?}")?;
            }
            writeln!(w)?;
        }
        Ok(())
    }
}
