//! The robot's parameters (docs/CONTROL.md, "Parameters"), with the paper's values as
//! defaults, and their validation.

use waylink_protocol::ControllerParams;

/// How a period's wheel-angle increment reaches the stepper accumulators (docs/CONTROL.md,
/// "Every stepper tick", eq 27).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IncrementMode {
    /// Δθ_j = ω_j·T_lag added once, at the first tick of the period (eq 27; the default).
    PerPeriod,
    /// ω_j·Δt added at every tick.
    PerTick,
}

/// Every parameter of the robot and its controller. Units: mm, s, rad.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotParams {
    /// Wheel track width w_T, mm.
    pub track_width: f64,
    /// Wheel diameter d_w, mm.
    pub wheel_diameter: f64,
    /// Wheel-rim travel per motor step, mm (step angle β = step / (d_w/2)).
    pub step_size: f64,
    /// Maximum motor angular velocity ω_1max = ω_2max, rad/s.
    pub max_motor_speed: f64,
    /// Stepper tick (timer interrupt) period Δt, s.
    pub tick: f64,
    /// Ticks per control period (T_lag = ticks × Δt).
    pub ticks_per_period: u32,
    /// Reference linear velocity v_r, mm/s.
    pub v_r: f64,
    /// Reference angular velocity ω_r, rad/s.
    pub omega_r: f64,
    /// User lower linear limit v_min, mm/s.
    pub v_min: f64,
    /// User upper linear limit v_max, mm/s.
    pub v_max: f64,
    /// User lower angular limit ω_min, rad/s.
    pub omega_min: f64,
    /// User upper angular limit ω_max, rad/s.
    pub omega_max: f64,
    /// Kanayama gain k1, 1/s.
    pub k1: f64,
    /// Kanayama gain k2, rad/mm².
    pub k2: f64,
    /// Kanayama gain k3, rad/mm.
    pub k3: f64,
    /// Waypoint transition distance d_T, mm.
    pub d_t: f64,
    /// Control periods between computing a command and driving the motors with it.
    pub command_delay: u32,
    /// How the increment is fed to the ticks.
    pub increment: IncrementMode,
}

impl Default for RobotParams {
    /// The paper's e-puck and its Pareto point A.
    fn default() -> Self {
        Self {
            track_width: 54.0,
            wheel_diameter: 40.0,
            step_size: 0.13,
            max_motor_speed: 3.25,
            tick: 0.001,
            ticks_per_period: 5,
            v_r: 40.0,
            omega_r: 0.0,
            v_min: 0.0,
            v_max: 41.0,
            omega_min: 0.0,
            omega_max: 0.747,
            k1: 0.0247,
            k2: 2.9671,
            k3: 0.552,
            d_t: 27.0,
            command_delay: 1,
            increment: IncrementMode::PerPeriod,
        }
    }
}

/// Longest command delay supported, in control periods.
pub const MAX_COMMAND_DELAY: u32 = 8;

/// A parameter outside its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter {name} = {value} is out of range: {range}")]
pub struct ParamError {
    /// Field name.
    pub name: &'static str,
    /// Offending value.
    pub value: f64,
    /// The valid range, in words.
    pub range: &'static str,
    /// Index in [`ControllerParams`] field order, for the protocol's refusal code (0 for the
    /// fields ControllerParams does not carry).
    pub index: u8,
}

fn check(
    name: &'static str,
    index: u8,
    value: f64,
    ok: bool,
    range: &'static str,
) -> Result<(), ParamError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value,
            range,
            index,
        })
    }
}

impl RobotParams {
    /// Names of every parameter, as used in overrides and JSON.
    pub fn names() -> Vec<String> {
        match serde_json::to_value(Self::default()) {
            Ok(serde_json::Value::Object(map)) => map.keys().cloned().collect(),
            _ => Vec::new(),
        }
    }

    /// Step angle β, rad.
    pub fn step_angle(&self) -> f64 {
        self.step_size / (self.wheel_diameter / 2.0)
    }

    /// Motor-limited rim speed a = d_w·ω_max/2, mm/s (eq 17).
    pub fn motor_speed_limit(&self) -> f64 {
        self.wheel_diameter * self.max_motor_speed / 2.0
    }

    /// Control period T_lag, s.
    pub fn period(&self) -> f64 {
        self.tick * f64::from(self.ticks_per_period)
    }

    /// Checks every parameter against its valid range.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.validate_controller()?;
        check(
            "track_width",
            0,
            self.track_width,
            self.track_width > 0.0,
            "> 0 mm",
        )?;
        check(
            "wheel_diameter",
            0,
            self.wheel_diameter,
            self.wheel_diameter > 0.0,
            "> 0 mm",
        )?;
        check(
            "step_size",
            0,
            self.step_size,
            self.step_size > 0.0,
            "> 0 mm",
        )?;
        check(
            "max_motor_speed",
            0,
            self.max_motor_speed,
            self.max_motor_speed > 0.0,
            "> 0 rad/s",
        )?;
        check(
            "tick",
            0,
            self.tick,
            self.tick > 0.0 && self.tick <= 1.0,
            "(0, 1] s",
        )?;
        check(
            "ticks_per_period",
            0,
            f64::from(self.ticks_per_period),
            (1..=1000).contains(&self.ticks_per_period),
            "1 to 1000",
        )?;
        check(
            "omega_r",
            0,
            self.omega_r,
            self.omega_r.abs() <= 10.0,
            "[-10, 10] rad/s",
        )?;
        check(
            "command_delay",
            0,
            f64::from(self.command_delay),
            self.command_delay <= MAX_COMMAND_DELAY,
            "0 to 8 periods",
        )
    }

    /// Checks the fields the ground station may set ([`ControllerParams`]).
    pub fn validate_controller(&self) -> Result<(), ParamError> {
        check("k1", 0, self.k1, (0.0..=5.0).contains(&self.k1), "[0, 5]")?;
        check("k2", 1, self.k2, (0.0..=5.0).contains(&self.k2), "[0, 5]")?;
        check("k3", 2, self.k3, (0.0..=5.0).contains(&self.k3), "[0, 5]")?;
        check(
            "v_r",
            3,
            self.v_r,
            (0.0..=200.0).contains(&self.v_r),
            "[0, 200] mm/s",
        )?;
        check(
            "v_min",
            4,
            self.v_min,
            (0.0..=self.v_max).contains(&self.v_min),
            "[0, v_max] mm/s",
        )?;
        check(
            "v_max",
            5,
            self.v_max,
            (self.v_min..=200.0).contains(&self.v_max),
            "[v_min, 200] mm/s",
        )?;
        check(
            "omega_min",
            6,
            self.omega_min,
            (0.0..=self.omega_max).contains(&self.omega_min),
            "[0, omega_max] rad/s",
        )?;
        check(
            "omega_max",
            7,
            self.omega_max,
            (self.omega_min..=10.0).contains(&self.omega_max),
            "[omega_min, 10] rad/s",
        )?;
        check(
            "d_t",
            8,
            self.d_t,
            self.d_t > 0.0 && self.d_t <= 500.0,
            "(0, 500] mm",
        )
    }

    /// These parameters with the controller fields replaced by `c`, validated.
    pub fn with_controller(&self, c: &ControllerParams) -> Result<Self, ParamError> {
        let next = Self {
            k1: f64::from(c.k1),
            k2: f64::from(c.k2),
            k3: f64::from(c.k3),
            v_r: f64::from(c.v_r),
            v_min: f64::from(c.v_min),
            v_max: f64::from(c.v_max),
            omega_min: f64::from(c.omega_min),
            omega_max: f64::from(c.omega_max),
            d_t: f64::from(c.d_t),
            ..*self
        };
        next.validate_controller()?;
        Ok(next)
    }

    /// The controller fields, as the protocol carries them.
    pub fn controller(&self) -> ControllerParams {
        ControllerParams {
            k1: self.k1 as f32,
            k2: self.k2 as f32,
            k3: self.k3 as f32,
            v_r: self.v_r as f32,
            v_min: self.v_min as f32,
            v_max: self.v_max as f32,
            omega_min: self.omega_min as f32,
            omega_max: self.omega_max as f32,
            d_t: self.d_t as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let p = RobotParams::default();
        p.validate().unwrap();
        assert!((p.step_angle() - 0.0065).abs() < 1e-12);
        assert!((p.motor_speed_limit() - 65.0).abs() < 1e-12);
        assert!((p.period() - 0.005).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_names_the_field_and_its_protocol_index() {
        let p = RobotParams {
            v_min: 50.0,
            ..RobotParams::default()
        };
        let error = p.validate().unwrap_err();
        assert_eq!((error.name, error.index), ("v_min", 4));
        let error = RobotParams {
            k2: f64::NAN,
            ..RobotParams::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(error.name, "k2");
        assert!(error.to_string().contains("k2 = NaN"));
        assert!(
            RobotParams {
                command_delay: 9,
                ..RobotParams::default()
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn controller_fields_round_trip_through_the_protocol() {
        let p = RobotParams::default();
        let back = p.with_controller(&p.controller()).unwrap();
        assert!((back.k2 - p.k2).abs() < 1e-6);
        let mut bad = p.controller();
        bad.d_t = 0.0;
        assert_eq!(p.with_controller(&bad).unwrap_err().index, 8);
    }
}
