//! The FMU's model: skyloop's car on its schedule's road and manoeuvre,
//! stepped under the four damper currents. Its variables are this struct's
//! fields (the `fmi-export` derive gives them value references and the FMI
//! 3.0 C API); `signals.rs` names their units for the model description.

use fmi::fmi3::{Fmi3Error, Fmi3Res, Fmi3Status};
use fmi_export::fmi3::{CSDoStepResult, Context, DefaultLoggingCategory, UserModel};
use fmi_export::FmuModel;
use skyloop_runtime::closed_loop::{Keep, PlantTask};
use skyloop_schedule::{ControllerKind, Schedule};

/// The schedule's file in the FMU's resources.
pub const SCHEDULE_FILE: &str = "schedule.toml";

/// `road_seed` when no importer set it: the schedule's own road.
pub const SCHEDULE_SEED: u32 = u32::MAX;

/// The plant task, once initialised.
pub struct Car {
    task: PlantTask,
}

impl std::fmt::Debug for Car {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Car")
    }
}

/// skyloop's car (vehicle, MR dampers, road, manoeuvre) as an FMU.
#[derive(FmuModel, Default, Debug)]
#[model(
    description = "skyloop's full car with four MR dampers on its schedule's road",
    co_simulation = true,
    model_exchange = false,
    user_model = false
)]
pub struct SkyloopCar {
    /// Seed of the ISO 8608 road (the schedule's own unless set: FMI 3.0's
    /// UInt32, so seeds up to 2^32 - 2).
    #[variable(causality = Parameter, variability = Fixed, start = 4294967295u32, initial = Exact)]
    road_seed: u32,
    /// Damper current command front-left (A).
    #[variable(causality = Input, variability = Continuous, start = 0.3)]
    current_fl_a: f64,
    /// Damper current command front-right (A).
    #[variable(causality = Input, variability = Continuous, start = 0.3)]
    current_fr_a: f64,
    /// Damper current command rear-left (A).
    #[variable(causality = Input, variability = Continuous, start = 0.3)]
    current_rl_a: f64,
    /// Damper current command rear-right (A).
    #[variable(causality = Input, variability = Continuous, start = 0.3)]
    current_rr_a: f64,
    /// Body vertical acceleration above the front-left wheel (m/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    accel_fl_mps2: f64,
    /// Body vertical acceleration above the front-right wheel (m/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    accel_fr_mps2: f64,
    /// Body vertical acceleration above the rear-left wheel (m/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    accel_rl_mps2: f64,
    /// Body vertical acceleration above the rear-right wheel (m/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    accel_rr_mps2: f64,
    /// Roll rate (rad/s).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    roll_rate_radps: f64,
    /// Pitch rate (rad/s).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    pitch_rate_radps: f64,
    /// Yaw rate (rad/s).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    yaw_rate_radps: f64,
    /// Suspension deflection front-left, compression positive (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    deflection_fl_m: f64,
    /// Suspension deflection front-right (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    deflection_fr_m: f64,
    /// Suspension deflection rear-left (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    deflection_rl_m: f64,
    /// Suspension deflection rear-right (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    deflection_rr_m: f64,
    /// Lateral acceleration of the CG (m/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    lateral_accel_mps2: f64,
    /// Vehicle speed (m/s).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    speed_mps: f64,
    /// Road-wheel steering angle (rad).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    steer_angle_rad: f64,
    /// Body heave at the CG, from static (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    heave_m: f64,
    /// Body heave rate (m/s).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    heave_rate_mps: f64,
    /// Body heave acceleration at the CG (m/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    heave_accel_mps2: f64,
    /// Pitch angle, nose down positive (rad).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    pitch_rad: f64,
    /// Pitch acceleration (rad/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    pitch_accel_radps2: f64,
    /// Roll angle, left side up positive (rad).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    roll_rad: f64,
    /// Roll acceleration (rad/s2).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    roll_accel_radps2: f64,
    /// Vertical tyre force fl (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    tyre_force_fl_n: f64,
    /// Vertical tyre force fr (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    tyre_force_fr_n: f64,
    /// Vertical tyre force rl (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    tyre_force_rl_n: f64,
    /// Vertical tyre force rr (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    tyre_force_rr_n: f64,
    /// Damper force fl, resisting compression positive (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    damper_force_fl_n: f64,
    /// Damper force fr, resisting compression positive (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    damper_force_fr_n: f64,
    /// Damper force rl, resisting compression positive (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    damper_force_rl_n: f64,
    /// Damper force rr, resisting compression positive (N).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    damper_force_rr_n: f64,
    /// Wheel vertical position fl, from static (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    wheel_fl_m: f64,
    /// Wheel vertical position fr, from static (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    wheel_fr_m: f64,
    /// Wheel vertical position rl, from static (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    wheel_rl_m: f64,
    /// Wheel vertical position rr, from static (m).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    wheel_rr_m: f64,
    /// Effective coil current fl (A).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    current_eff_fl_a: f64,
    /// Effective coil current fr (A).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    current_eff_fr_a: f64,
    /// Effective coil current rl (A).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    current_eff_rl_a: f64,
    /// Effective coil current rr (A).
    #[variable(causality = Output, variability = Continuous, start = 0.0)]
    current_eff_rr_a: f64,
    #[variable(skip = true)]
    car: Option<Car>,
}

impl SkyloopCar {
    /// Loads the schedule from the FMU's resources and settles the car.
    fn load(&mut self, resources: &std::path::Path) -> Result<(), String> {
        let path = resources.join(SCHEDULE_FILE);
        let schedule = Schedule::load(&path).map_err(|e| e.to_string())?;
        let schedule = if self.road_seed == SCHEDULE_SEED {
            schedule
        } else {
            schedule.with_road_seed(self.road_seed as u64)
        };
        let task = PlantTask::new(&schedule, ControllerKind::Constant, Keep::Figures)
            .map_err(|e| e.to_string())?;
        self.car = Some(Car { task });
        self.publish();
        Ok(())
    }

    /// Copies the state after the last step into the outputs.
    fn publish(&mut self) {
        let Some(car) = &self.car else { return };
        let t = car.task.truth();
        let s = car.task.state();
        let o = &s.out;
        [
            self.accel_fl_mps2,
            self.accel_fr_mps2,
            self.accel_rl_mps2,
            self.accel_rr_mps2,
        ] = [t[0], t[1], t[2], t[3]];
        [
            self.roll_rate_radps,
            self.pitch_rate_radps,
            self.yaw_rate_radps,
        ] = [t[4], t[5], t[6]];
        [
            self.deflection_fl_m,
            self.deflection_fr_m,
            self.deflection_rl_m,
            self.deflection_rr_m,
        ] = [t[7], t[8], t[9], t[10]];
        [
            self.lateral_accel_mps2,
            self.speed_mps,
            self.steer_angle_rad,
        ] = [t[11], t[12], t[13]];
        (self.heave_m, self.heave_rate_mps, self.heave_accel_mps2) =
            (s.heave_m, s.heave_rate_mps, o.heave_accel_mps2);
        (
            self.pitch_rad,
            self.pitch_accel_radps2,
            self.roll_rad,
            self.roll_accel_radps2,
        ) = (
            s.pitch_rad,
            o.pitch_accel_radps2,
            s.roll_rad,
            o.roll_accel_radps2,
        );
        [
            self.tyre_force_fl_n,
            self.tyre_force_fr_n,
            self.tyre_force_rl_n,
            self.tyre_force_rr_n,
        ] = o.tyre_force_n;
        [
            self.damper_force_fl_n,
            self.damper_force_fr_n,
            self.damper_force_rl_n,
            self.damper_force_rr_n,
        ] = o.damper_force_n;
        [
            self.wheel_fl_m,
            self.wheel_fr_m,
            self.wheel_rl_m,
            self.wheel_rr_m,
        ] = s.wheel_m;
        [
            self.current_eff_fl_a,
            self.current_eff_fr_a,
            self.current_eff_rl_a,
            self.current_eff_rr_a,
        ] = o.current_eff_a;
    }
}

impl UserModel for SkyloopCar {
    type LoggingCategory = DefaultLoggingCategory;

    fn configurate(&mut self, context: &dyn Context<Self>) -> Result<(), Fmi3Error> {
        self.load(context.resource_path()).map_err(|e| {
            context.log(
                Fmi3Status::from(Fmi3Error::Error),
                DefaultLoggingCategory::default(),
                format_args!("skyloop car: {e}"),
            );
            Fmi3Error::Error
        })
    }

    fn do_step(
        &mut self,
        context: &mut dyn Context<Self>,
        t: f64,
        step_s: f64,
        _no_prior: bool,
    ) -> Result<CSDoStepResult, Fmi3Error> {
        let Some(car) = &mut self.car else {
            return Err(Fmi3Error::Error);
        };
        // The car steps at its own fixed 1 ms: a communication step must be a whole number of them.
        let plant_s = car.task.step_s();
        let steps = (step_s / plant_s).round();
        if steps < 1.0 || (steps * plant_s - step_s).abs() > 1e-9 * plant_s.max(step_s) {
            context.log(Fmi3Status::from(Fmi3Error::Error), DefaultLoggingCategory::default(), format_args!("skyloop car: a step of {step_s} s is not a whole number of its {plant_s} s steps"));
            return Err(Fmi3Error::Error);
        }
        let current_a = [
            self.current_fl_a,
            self.current_fr_a,
            self.current_rl_a,
            self.current_rr_a,
        ];
        for _ in 0..steps as u64 {
            car.task.step(current_a);
        }
        let finite = car.task.is_finite();
        self.publish();
        let end = t + step_s;
        context.set_time(end);
        if !finite {
            return Err(Fmi3Error::Error);
        }
        Ok(CSDoStepResult::completed(end))
    }

    fn calculate_values(&mut self, _context: &dyn Context<Self>) -> Result<Fmi3Res, Fmi3Error> {
        Ok(Fmi3Res::OK)
    }
}
