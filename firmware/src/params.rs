//! The robot's parameters (docs/CONTROL.md, "Parameters"), with the paper's values as defaults, and
//! their validation. The twelve the ground station may set ([`ControllerParams`]) are described
//! once, in [`CONTROLLER_PARAMS`] and [`CONTROLLER_ORDERS`]: names, units, defaults and ranges,
//! which the validation reads and the daemon's API serves.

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
    /// Effective wheel track width w_T, mm: the control law's (eqs 4, 17) and the dead
    /// reckoning's (eq 31); UMBmark corrects it.
    pub track_width: f64,
    /// Nominal wheel diameter d_w, mm: with `step_size` it sets the motors' step angle β and
    /// the motor limit (eq 17).
    pub wheel_diameter: f64,
    /// Effective diameter of the right wheel d_1, mm: eq 4's and the dead reckoning's for that
    /// wheel (a step moves its rim `step_size · d_1 / d_w`); UMBmark corrects it.
    pub right_wheel_diameter: f64,
    /// Effective diameter of the left wheel d_2, mm, as `right_wheel_diameter`.
    pub left_wheel_diameter: f64,
    /// Wheel-rim travel per motor step of a wheel of the nominal diameter, mm (step angle
    /// β = step / (d_w/2)).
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
            track_width: controller_default("track_width"),
            wheel_diameter: 40.0,
            right_wheel_diameter: controller_default("right_wheel_diameter"),
            left_wheel_diameter: controller_default("left_wheel_diameter"),
            step_size: 0.13,
            max_motor_speed: 3.25,
            tick: 0.001,
            ticks_per_period: 5,
            v_r: controller_default("v_r"),
            omega_r: 0.0,
            v_min: controller_default("v_min"),
            v_max: controller_default("v_max"),
            omega_min: controller_default("omega_min"),
            omega_max: controller_default("omega_max"),
            k1: controller_default("k1"),
            k2: controller_default("k2"),
            k3: controller_default("k3"),
            d_t: controller_default("d_t"),
            command_delay: 1,
            increment: IncrementMode::PerPeriod,
        }
    }
}

/// Longest command delay supported, in control periods.
pub const MAX_COMMAND_DELAY: u32 = 8;

/// One controller parameter: an entry of [`CONTROLLER_PARAMS`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Param {
    /// Field name in [`ControllerParams`] and [`RobotParams`], in overrides and in the API.
    pub name: &'static str,
    /// Name as the UI shows it (k₁, ω_max).
    pub label: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// What it does, in a few words.
    pub description: &'static str,
    /// The paper's value (Pareto point A).
    pub default: f64,
    /// Lower bound.
    pub min: f64,
    /// Whether the lower bound itself is refused (d_T > 0).
    pub min_exclusive: bool,
    /// Upper bound, always allowed itself.
    pub max: f64,
}

impl Param {
    /// Whether `value` is within this parameter's own bounds (the [`CONTROLLER_ORDERS`] aside).
    pub fn admits(&self, value: f64) -> bool {
        let above_min = if self.min_exclusive {
            value > self.min
        } else {
            value >= self.min
        };
        above_min && value <= self.max
    }
}

/// A rule between two controller parameters: the value of `lower` must not exceed that of
/// `upper`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Order {
    /// Name of the parameter that must be the smaller (or equal).
    pub lower: &'static str,
    /// Name of the parameter that must be the larger (or equal).
    pub upper: &'static str,
}

/// The controller parameters, in the order of [`ControllerParams`]' fields: a refusal's
/// `OutOfRange` index is an index into this table.
pub const CONTROLLER_PARAMS: [Param; 12] = [
    Param {
        name: "k1",
        label: "k₁",
        unit: "1/s",
        description: "Kanayama gain on the longitudinal error x_e",
        default: 0.0247,
        min: 0.0,
        min_exclusive: false,
        max: 5.0,
    },
    Param {
        name: "k2",
        label: "k₂",
        unit: "rad/mm²",
        description: "Kanayama gain on the lateral error y_e",
        default: 2.9671,
        min: 0.0,
        min_exclusive: false,
        max: 5.0,
    },
    Param {
        name: "k3",
        label: "k₃",
        unit: "rad/mm",
        description: "Kanayama gain on the heading error θ_e",
        default: 0.552,
        min: 0.0,
        min_exclusive: false,
        max: 5.0,
    },
    Param {
        name: "v_r",
        label: "v_r",
        unit: "mm/s",
        description: "Reference linear velocity",
        default: 40.0,
        min: 0.0,
        min_exclusive: false,
        max: 200.0,
    },
    Param {
        name: "v_min",
        label: "v_min",
        unit: "mm/s",
        description: "Lower limit of the commanded linear velocity",
        default: 0.0,
        min: 0.0,
        min_exclusive: false,
        max: 200.0,
    },
    Param {
        name: "v_max",
        label: "v_max",
        unit: "mm/s",
        description: "Upper limit of the commanded linear velocity",
        default: 41.0,
        min: 0.0,
        min_exclusive: false,
        max: 200.0,
    },
    Param {
        name: "omega_min",
        label: "ω_min",
        unit: "rad/s",
        description: "Lower limit of the commanded angular velocity",
        default: 0.0,
        min: 0.0,
        min_exclusive: false,
        max: 10.0,
    },
    Param {
        name: "omega_max",
        label: "ω_max",
        unit: "rad/s",
        description: "Upper limit of the commanded angular velocity",
        default: 0.747,
        min: 0.0,
        min_exclusive: false,
        max: 10.0,
    },
    Param {
        name: "d_t",
        label: "d_T",
        unit: "mm",
        description: "Waypoint transition distance: this close to its target, the robot heads for the next waypoint",
        default: 27.0,
        min: 0.0,
        min_exclusive: true,
        max: 500.0,
    },
    Param {
        name: "track_width",
        label: "w_T",
        unit: "mm",
        description: "Effective track width: the distance between the wheels' contact points (UMBmark's E_b corrects it)",
        default: 54.0,
        min: 10.0,
        min_exclusive: false,
        max: 500.0,
    },
    Param {
        name: "right_wheel_diameter",
        label: "d₁",
        unit: "mm",
        description: "Effective diameter of the right wheel (UMBmark's E_d corrects the ratio of the two)",
        default: 40.0,
        min: 10.0,
        min_exclusive: false,
        max: 200.0,
    },
    Param {
        name: "left_wheel_diameter",
        label: "d₂",
        unit: "mm",
        description: "Effective diameter of the left wheel",
        default: 40.0,
        min: 10.0,
        min_exclusive: false,
        max: 200.0,
    },
];

/// The rules between controller parameters.
pub const CONTROLLER_ORDERS: [Order; 2] = [
    Order {
        lower: "v_min",
        upper: "v_max",
    },
    Order {
        lower: "omega_min",
        upper: "omega_max",
    },
];

/// The values of the controller parameters, in [`CONTROLLER_PARAMS`] order.
pub type ControllerValues = [f64; CONTROLLER_PARAMS.len()];

/// The index in [`CONTROLLER_PARAMS`] (and among [`ControllerParams`]' fields) of the
/// controller parameter named `name`.
pub fn controller_index(name: &str) -> Option<usize> {
    CONTROLLER_PARAMS.iter().position(|p| p.name == name)
}

/// The table's default of the controller parameter named `name` (NaN, which never validates,
/// for a name the table lacks).
fn controller_default(name: &str) -> f64 {
    controller_index(name).map_or(f64::NAN, |i| CONTROLLER_PARAMS[i].default)
}

/// The field of `params` that is entry `index` of [`CONTROLLER_PARAMS`].
///
/// # Panics
///
/// If `index` is not an index of the table.
pub fn controller_field(params: &ControllerParams, index: usize) -> f32 {
    let mut copy = *params;
    *controller_field_mut(&mut copy, index)
}

/// The field of `params` that is entry `index` of [`CONTROLLER_PARAMS`], to set it.
///
/// # Panics
///
/// If `index` is not an index of the table.
pub fn controller_field_mut(params: &mut ControllerParams, index: usize) -> &mut f32 {
    match index {
        0 => &mut params.k1,
        1 => &mut params.k2,
        2 => &mut params.k3,
        3 => &mut params.v_r,
        4 => &mut params.v_min,
        5 => &mut params.v_max,
        6 => &mut params.omega_min,
        7 => &mut params.omega_max,
        8 => &mut params.d_t,
        9 => &mut params.track_width,
        10 => &mut params.right_wheel_diameter,
        11 => &mut params.left_wheel_diameter,
        _ => panic!("no controller parameter {index}"),
    }
}

/// Whether `value`, the value of `param`, keeps every [`CONTROLLER_ORDERS`] rule with another
/// parameter whose own value is within its bounds (one that is not is refused by itself).
fn ordered(param: &Param, value: f64, values: &ControllerValues) -> bool {
    let admitted = |name| {
        controller_index(name)
            .filter(|&j| CONTROLLER_PARAMS[j].admits(values[j]))
            .map(|j| values[j])
    };
    CONTROLLER_ORDERS.iter().all(|order| {
        if order.lower == param.name {
            admitted(order.upper).is_none_or(|upper| value <= upper)
        } else if order.upper == param.name {
            admitted(order.lower).is_none_or(|lower| value >= lower)
        } else {
            true
        }
    })
}

/// Checks controller parameter values against [`CONTROLLER_PARAMS`] and
/// [`CONTROLLER_ORDERS`]; the error names the first refused, in table order.
pub fn check_controller(values: &ControllerValues) -> Result<(), ParamError> {
    for (index, (param, &value)) in CONTROLLER_PARAMS.iter().zip(values).enumerate() {
        if !(param.admits(value) && ordered(param, value, values)) {
            let index = index as u8;
            return Err(ParamError {
                name: param.name,
                value,
                range: Range::Controller(index),
                index,
            });
        }
    }
    Ok(())
}

/// A parameter's valid range, as an error message states it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// The range of the controller parameter at this index of [`CONTROLLER_PARAMS`]: its
    /// bounds, or the parameter a [`CONTROLLER_ORDERS`] rule bounds it by (`[0, v_max] mm/s`).
    Controller(u8),
    /// Another parameter's range, in words.
    Words(&'static str),
}

impl core::fmt::Display for Range {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let index = match *self {
            Range::Controller(index) => usize::from(index),
            Range::Words(words) => return f.write_str(words),
        };
        let param = &CONTROLLER_PARAMS[index];
        let lower = CONTROLLER_ORDERS.iter().find(|o| o.upper == param.name);
        let upper = CONTROLLER_ORDERS.iter().find(|o| o.lower == param.name);
        f.write_str(if param.min_exclusive { "(" } else { "[" })?;
        match lower {
            Some(order) => f.write_str(order.lower)?,
            None => write!(f, "{}", param.min)?,
        }
        f.write_str(", ")?;
        match upper {
            Some(order) => f.write_str(order.upper)?,
            None => write!(f, "{}", param.max)?,
        }
        write!(f, "] {}", param.unit)
    }
}

/// A parameter outside its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter {name} = {value} is out of range: {range}")]
pub struct ParamError {
    /// Field name.
    pub name: &'static str,
    /// Offending value.
    pub value: f64,
    /// The valid range.
    pub range: Range,
    /// Index in [`CONTROLLER_PARAMS`] (and [`ControllerParams`] field order), for the
    /// protocol's refusal code (0 for the fields ControllerParams does not carry).
    pub index: u8,
}

fn check(name: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), ParamError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value,
            range: Range::Words(range),
            index: 0,
        })
    }
}

impl RobotParams {
    /// Step angle β, rad.
    pub fn step_angle(&self) -> f64 {
        self.step_size / (self.wheel_diameter / 2.0)
    }

    /// Motor-limited rim speed a = d_w·ω_max/2, mm/s (eq 17).
    pub fn motor_speed_limit(&self) -> f64 {
        self.wheel_diameter * self.max_motor_speed / 2.0
    }

    /// Rim travel per step of the right and the left wheel, mm: `step_size · d_j / d_w` (the
    /// nominal step for a wheel of the nominal diameter, bit for bit).
    pub fn wheel_steps(&self) -> [f64; 2] {
        [
            self.step_size * (self.right_wheel_diameter / self.wheel_diameter),
            self.step_size * (self.left_wheel_diameter / self.wheel_diameter),
        ]
    }

    /// Control period T_lag, s.
    pub fn period(&self) -> f64 {
        self.tick * f64::from(self.ticks_per_period)
    }

    /// Checks every parameter against its valid range.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.validate_controller()?;
        check(
            "wheel_diameter",
            self.wheel_diameter,
            self.wheel_diameter > 0.0,
            "> 0 mm",
        )?;
        check("step_size", self.step_size, self.step_size > 0.0, "> 0 mm")?;
        check(
            "max_motor_speed",
            self.max_motor_speed,
            self.max_motor_speed > 0.0,
            "> 0 rad/s",
        )?;
        check(
            "tick",
            self.tick,
            self.tick > 0.0 && self.tick <= 1.0,
            "(0, 1] s",
        )?;
        check(
            "ticks_per_period",
            f64::from(self.ticks_per_period),
            (1..=1000).contains(&self.ticks_per_period),
            "1 to 1000",
        )?;
        check(
            "omega_r",
            self.omega_r,
            self.omega_r.abs() <= 10.0,
            "[-10, 10] rad/s",
        )?;
        check(
            "command_delay",
            f64::from(self.command_delay),
            self.command_delay <= MAX_COMMAND_DELAY,
            "0 to 8 periods",
        )
    }

    /// Checks the fields the ground station may set ([`ControllerParams`]) against
    /// [`CONTROLLER_PARAMS`].
    pub fn validate_controller(&self) -> Result<(), ParamError> {
        check_controller(&[
            self.k1,
            self.k2,
            self.k3,
            self.v_r,
            self.v_min,
            self.v_max,
            self.omega_min,
            self.omega_max,
            self.d_t,
            self.track_width,
            self.right_wheel_diameter,
            self.left_wheel_diameter,
        ])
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
            track_width: f64::from(c.track_width),
            right_wheel_diameter: f64::from(c.right_wheel_diameter),
            left_wheel_diameter: f64::from(c.left_wheel_diameter),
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
            track_width: self.track_width as f32,
            right_wheel_diameter: self.right_wheel_diameter as f32,
            left_wheel_diameter: self.left_wheel_diameter as f32,
        }
    }
}

/// The velocities that a control period's wheel steps measure (eqs 3 and 31), from the
/// parameters in use. The firmware computes them when the parameters change, since each takes
/// a division or two in software `f64` and the metrics and the telemetry need them every
/// period; the simulator measures with the same.
///
/// Each wheel has its own step ([`RobotParams::wheel_steps`], which UMBmark corrects), written
/// as their mean m and half-difference d: s_r = m + d, s_l = m − d. Then v = (s_r·n_r +
/// s_l·n_l) / 2 / T_lag = (m·(n_r + n_l) + d·(n_r − n_l)) / 2 / T_lag and ω = (m·(n_r − n_l) +
/// d·(n_r + n_l)) / w_T / T_lag. For wheels of one diameter d is 0 and m the nominal step, so
/// the figures are bit for bit those of the nominal step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRates {
    /// mm/s per step of the wheels' sum: m / 2 / T_lag (the nominal step / 2 / T_lag for
    /// wheels of one diameter).
    linear: f64,
    /// mm/s per step of the right wheel less the left's: d / 2 / T_lag.
    linear_skew: f64,
    /// rad/s per step of the right wheel less the left's: m / w_T / T_lag.
    angular: f64,
    /// rad/s per step of the wheels' sum: d / w_T / T_lag.
    angular_skew: f64,
}

impl StepRates {
    /// The rates of `params`.
    pub fn of(params: &RobotParams) -> Self {
        let [right, left] = params.wheel_steps();
        let (mean, half_difference) = ((right + left) / 2.0, (right - left) / 2.0);
        let period = params.period();
        Self {
            linear: mean / 2.0 / period,
            linear_skew: half_difference / 2.0 / period,
            angular: mean / params.track_width / period,
            angular_skew: half_difference / params.track_width / period,
        }
    }

    /// The linear velocity of a period's `[right, left]` steps, mm/s.
    pub fn linear(&self, [right, left]: [i32; 2]) -> f64 {
        self.linear * f64::from(right + left) + self.linear_skew * f64::from(right - left)
    }

    /// The angular velocity of a period's `[right, left]` steps, rad/s.
    pub fn angular(&self, [right, left]: [i32; 2]) -> f64 {
        self.angular * f64::from(right - left) + self.angular_skew * f64::from(right + left)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::ToString;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let p = RobotParams::default();
        p.validate().unwrap();
        assert!((p.step_angle() - 0.0065).abs() < 1e-12);
        assert!((p.motor_speed_limit() - 65.0).abs() < 1e-12);
        assert!((p.period() - 0.005).abs() < 1e-12);
    }

    /// The table's defaults, as values in table order.
    fn defaults() -> ControllerValues {
        CONTROLLER_PARAMS.map(|p| p.default)
    }

    #[test]
    fn the_tables_defaults_validate_and_are_the_robots() {
        check_controller(&defaults()).unwrap();
        let robot = RobotParams::default().controller();
        for (index, param) in CONTROLLER_PARAMS.iter().enumerate() {
            assert_eq!(
                controller_field(&robot, index),
                param.default as f32,
                "{}",
                param.name
            );
            assert_eq!(controller_index(param.name), Some(index));
        }
        assert_eq!(controller_index("gain"), None);
        for order in CONTROLLER_ORDERS {
            let (lower, upper) = (
                controller_index(order.lower).unwrap(),
                controller_index(order.upper).unwrap(),
            );
            assert!(lower < upper, "{order:?}");
        }
    }

    /// The indices of the parameters an order ties entry `index` to.
    fn partners(index: usize) -> std::vec::Vec<usize> {
        let name = CONTROLLER_PARAMS[index].name;
        CONTROLLER_ORDERS
            .iter()
            .filter_map(|order| {
                if name == order.lower {
                    Some(order.upper)
                } else if name == order.upper {
                    Some(order.lower)
                } else {
                    None
                }
            })
            .map(|other| controller_index(other).unwrap())
            .collect()
    }

    /// Each bound of `param` with a value just inside and one just outside it, in the steps of
    /// the type `from` converts to (`up` and `down` give its next value either way).
    fn edges<T: Copy>(
        param: &Param,
        from: fn(f64) -> T,
        up: fn(T) -> T,
        down: fn(T) -> T,
    ) -> [(T, T, T); 2] {
        let (min, max) = (from(param.min), from(param.max));
        let lower = if param.min_exclusive {
            (min, up(min), min)
        } else {
            (min, min, down(min))
        };
        [lower, (max, max, up(max))]
    }

    #[test]
    fn every_bound_is_enforced_and_a_refusal_names_its_entry() {
        for (index, param) in CONTROLLER_PARAMS.iter().enumerate() {
            // An order partner sits on the same bound, so that the order holds just inside.
            for (bound, inside, outside) in edges(param, |v| v, f64::next_up, f64::next_down) {
                let mut values = defaults();
                for partner in partners(index) {
                    values[partner] = bound;
                }
                values[index] = inside;
                check_controller(&values)
                    .unwrap_or_else(|e| panic!("{} = {inside}: {e}", param.name));
                values[index] = outside;
                let error = check_controller(&values).unwrap_err();
                assert_eq!(
                    (error.name, usize::from(error.index), error.value),
                    (param.name, index, outside)
                );
                assert!(error.to_string().contains(param.unit), "{error}");
            }
            // The robot's own check (SetParams), on the f32 values the protocol carries.
            let robot = RobotParams::default();
            for (bound, inside, outside) in edges(param, |v| v as f32, f32::next_up, f32::next_down)
            {
                let mut sent = robot.controller();
                for partner in partners(index) {
                    *controller_field_mut(&mut sent, partner) = bound;
                }
                *controller_field_mut(&mut sent, index) = inside;
                robot
                    .with_controller(&sent)
                    .unwrap_or_else(|e| panic!("{} = {inside}: {e}", param.name));
                *controller_field_mut(&mut sent, index) = outside;
                let error = robot.with_controller(&sent).unwrap_err();
                assert_eq!((error.name, usize::from(error.index)), (param.name, index));
            }
        }
    }

    #[test]
    fn a_crossed_order_refuses_its_lower_parameter() {
        for order in CONTROLLER_ORDERS {
            let (lower, upper) = (
                controller_index(order.lower).unwrap(),
                controller_index(order.upper).unwrap(),
            );
            let mut values = defaults();
            values[lower] = 1.0;
            values[upper] = 1.0;
            check_controller(&values).unwrap();
            values[lower] = 1.0_f64.next_up();
            let error = check_controller(&values).unwrap_err();
            assert_eq!(error.name, order.lower);
            assert!(
                error.range.to_string().contains(order.upper),
                "{}",
                error.range
            );
        }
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
    fn every_robot_parameter_is_checked_against_its_range() {
        let ok = RobotParams::default();
        let refused = [
            (
                "wheel_diameter",
                RobotParams {
                    wheel_diameter: 0.0,
                    ..ok
                },
            ),
            (
                "step_size",
                RobotParams {
                    step_size: 0.0,
                    ..ok
                },
            ),
            (
                "max_motor_speed",
                RobotParams {
                    max_motor_speed: 0.0,
                    ..ok
                },
            ),
            ("tick", RobotParams { tick: 0.0, ..ok }),
            (
                "tick",
                RobotParams {
                    tick: 1.0f64.next_up(),
                    ..ok
                },
            ),
            (
                "ticks_per_period",
                RobotParams {
                    ticks_per_period: 0,
                    ..ok
                },
            ),
            (
                "ticks_per_period",
                RobotParams {
                    ticks_per_period: 1001,
                    ..ok
                },
            ),
            (
                "omega_r",
                RobotParams {
                    omega_r: 10.0f64.next_up(),
                    ..ok
                },
            ),
            (
                "omega_r",
                RobotParams {
                    omega_r: (-10.0f64).next_down(),
                    ..ok
                },
            ),
            (
                "command_delay",
                RobotParams {
                    command_delay: 9,
                    ..ok
                },
            ),
        ];
        for (name, params) in refused {
            let error = params.validate().unwrap_err();
            assert_eq!((error.name, error.index), (name, 0), "{params:?}");
        }
        let error = RobotParams { tick: 0.0, ..ok }.validate().unwrap_err();
        assert_eq!(
            error.to_string(),
            "parameter tick = 0 is out of range: (0, 1] s"
        );
        let tiny = f64::MIN_POSITIVE;
        let edges = [
            RobotParams {
                wheel_diameter: tiny,
                step_size: tiny,
                max_motor_speed: tiny,
                tick: 1.0,
                ticks_per_period: 1000,
                omega_r: -10.0,
                command_delay: MAX_COMMAND_DELAY,
                ..ok
            },
            RobotParams {
                tick: tiny,
                ticks_per_period: 1,
                omega_r: 10.0,
                command_delay: 0,
                ..ok
            },
        ];
        for params in edges {
            params
                .validate()
                .unwrap_or_else(|e| panic!("{params:?}: {e}"));
        }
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

    #[test]
    fn a_range_reads_as_the_table_says_it() {
        let error = |index: usize, value: f64| {
            let mut values = defaults();
            values[index] = value;
            check_controller(&values).unwrap_err().to_string()
        };
        assert_eq!(
            error(5, 500.0),
            "parameter v_max = 500 is out of range: [v_min, 200] mm/s"
        );
        assert_eq!(
            error(8, 0.0),
            "parameter d_t = 0 is out of range: (0, 500] mm"
        );
        assert_eq!(
            error(0, -1.0),
            "parameter k1 = -1 is out of range: [0, 5] 1/s"
        );
    }

    #[test]
    fn measured_velocities_use_each_wheels_step() {
        // Wheels of one diameter: bit for bit the nominal step's figures.
        let nominal = RobotParams::default();
        let rates = StepRates::of(&nominal);
        let period = nominal.period();
        for steps in [[0, 0], [1, 0], [0, 1], [2, 1], [-1, 2], [3, 3]] {
            let (sum, difference) = (
                f64::from(steps[0] + steps[1]),
                f64::from(steps[0] - steps[1]),
            );
            assert_eq!(rates.linear(steps), nominal.step_size / 2.0 / period * sum);
            assert_eq!(
                rates.angular(steps),
                nominal.step_size / nominal.track_width / period * difference
            );
        }
        // A right wheel 1 % larger than the left: each wheel's steps at its own size.
        let corrected = RobotParams {
            right_wheel_diameter: nominal.wheel_diameter * 1.01,
            ..nominal
        };
        let rates = StepRates::of(&corrected);
        let [right, left] = corrected.wheel_steps();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12 * b.abs().max(1.0);
        assert!(close(rates.linear([1, 0]), right / 2.0 / period));
        assert!(close(rates.linear([0, 1]), left / 2.0 / period));
        assert!(close(
            rates.angular([1, 0]),
            right / corrected.track_width / period
        ));
        assert!(close(
            rates.angular([0, 1]),
            -left / corrected.track_width / period
        ));
        assert!(close(
            rates.linear([2, 3]),
            (2.0 * right + 3.0 * left) / 2.0 / period
        ));
    }
}
