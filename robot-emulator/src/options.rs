//! Settings of an emulated robot, as command-line flags (`robot-emulator serve --speed 20`)
//! or as the daemon's `emulator:speed=20,loss=0.1` address: one definition serves both.

use clap::{Args, Parser};
use waylink_protocol::PROTOCOL_VERSION;
use waylink_protocol::sim::LinkModel;

use waylink_firmware::params::{ParamError, RobotParams};
use waylink_firmware::robot::DEFAULT_STALL_TIMEOUT_MS;
use waylink_firmware::{FailsafeAction, FirmwareConfig, Pose};
use waylink_host::speed::speed;
use waylink_host::umbmark::Geometry;

use crate::link::{EmulatedFirmware, LinkConfig, MAX_CAPACITY, boot};

/// Why emulator options or parameter overrides do not hold; each names the item at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptionsError {
    /// An item of a `key=value` list has no `=`.
    #[error("`{0}` is not key=value")]
    NotKeyValue(String),
    /// A key or value was refused (the flag parser's own sentence).
    #[error("{0}")]
    Flag(String),
    /// A parameter override has no `=`.
    #[error("parameter `{0}` is not NAME=VALUE")]
    ParamSyntax(String),
    /// A parameter override names no parameter.
    #[error("unknown parameter `{name}` (known: {known})")]
    UnknownParam {
        /// The name given.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// A parameter override's value is not of the parameter's type.
    #[error("bad parameter value: {0}")]
    ParamValue(String),
    /// The parameters with the overrides break a rule.
    #[error(transparent)]
    Params(#[from] ParamError),
}

/// How the emulated robot and its link behave.
#[derive(Debug, Clone, Args)]
pub struct EmulatorOptions {
    /// Robot time per wall time (the link and protocol timers stay on the wall clock), within
    /// [`SPEED_RANGE`](waylink_host::speed::SPEED_RANGE).
    #[arg(long, default_value_t = 1.0, value_parser = speed)]
    pub speed: f64,
    /// Link speed in baud (10 bits per byte) for the pacing of both directions.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Probability that a frame is lost, each direction.
    #[arg(long, default_value_t = 0.0, value_parser = probability)]
    pub loss: f64,
    /// Probability that each byte is corrupted, each direction.
    #[arg(long, default_value_t = 0.0, value_parser = probability)]
    pub corrupt: f64,
    /// Probability that a frame is delivered twice, each direction.
    #[arg(long, default_value_t = 0.0, value_parser = probability)]
    pub duplicate: f64,
    /// Extra latency each way, ms.
    #[arg(long, default_value_t = 0)]
    pub latency: u32,
    /// Random extra latency each way, 0 to this many ms.
    #[arg(long, default_value_t = 0)]
    pub jitter: u32,
    /// Link silent both ways from FROM to TO ms after start (repeatable), e.g. 10000-15000.
    #[arg(long, value_parser = outage)]
    pub outage: Vec<(u64, u64)>,
    /// Seed of the fault draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Telemetry frames per second, 1 to 200.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u16).range(1..=200))]
    pub telemetry_hz: u16,
    /// Waypoints a mission may hold.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u16).range(2..=MAX_CAPACITY as i64))]
    pub capacity: u16,
    /// Ground silence after which the failsafe acts while driving, ms.
    #[arg(long, default_value_t = 3000)]
    pub failsafe_timeout: u32,
    /// What the failsafe does: stop, or continue.
    #[arg(long, default_value = "stop", value_parser = failsafe)]
    pub failsafe: FailsafeAction,
    /// Robot time without progress toward the target after which the robot stops and ends
    /// the mission stalled, ms (0: never).
    #[arg(long, default_value_t = DEFAULT_STALL_TIMEOUT_MS)]
    pub stall_timeout: u32,
    /// Dead-reckoned pose at boot: x,y,theta (mm, mm, rad).
    #[arg(long, default_value = "200,200,0", value_parser = pose)]
    pub start: Pose,
    /// Override a robot parameter, NAME=VALUE (repeatable), e.g. k1=0.03 or v_max=60.
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// The wheels' true geometry, unlike the robot's own (UMBmark's systematic errors).
    #[command(flatten)]
    pub odometry: OdometryErrors,
    /// Boot id (random by default).
    #[arg(long, hide = true)]
    pub boot_id: Option<u32>,
    /// Protocol version to speak (to emulate incompatible firmware).
    #[arg(long, hide = true, default_value_t = PROTOCOL_VERSION)]
    pub protocol_version: u8,
}

#[derive(Parser)]
#[command(no_binary_name = true)]
struct KeyValueOptions {
    #[command(flatten)]
    options: EmulatorOptions,
}

impl Default for EmulatorOptions {
    fn default() -> Self {
        Self::from_key_values("").expect("defaults parse")
    }
}

impl EmulatorOptions {
    /// Parses `key=value` pairs separated by commas or colons, with the flag names as keys
    /// (`speed=20,loss=0.1,outage=5000-10000,param=k1=0.03`).
    pub fn from_key_values(text: &str) -> Result<Self, OptionsError> {
        let mut args = Vec::new();
        for pair in text
            .split([',', ';'])
            .map(str::trim)
            .filter(|p| !p.is_empty())
        {
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| OptionsError::NotKeyValue(pair.to_string()))?;
            args.push(format!("--{}", key.trim().replace('_', "-")));
            args.push(value.trim().to_string());
        }
        KeyValueOptions::try_parse_from(args)
            .map(|o| o.options)
            .map_err(|e| {
                let text = e.render().to_string();
                OptionsError::Flag(
                    text.lines()
                        .next()
                        .unwrap_or("invalid emulator options")
                        .trim_start_matches("error: ")
                        .to_string(),
                )
            })
    }

    /// The emulated robot these options describe, booted, and its link settings.
    pub fn boot(&self) -> Result<(Box<EmulatedFirmware>, LinkConfig), OptionsError> {
        let (firmware, link) = self.configs()?;
        let boot_id = self.boot_id.unwrap_or_else(rand::random);
        Ok((boot(firmware, boot_id)?, link))
    }

    /// The firmware and link settings these options describe.
    pub fn configs(&self) -> Result<(FirmwareConfig, LinkConfig), OptionsError> {
        let params = apply_params(RobotParams::default(), &self.params)?;
        let firmware = FirmwareConfig {
            params,
            start_pose: self.start,
            capacity: self.capacity,
            telemetry_hz: self.telemetry_hz,
            failsafe_timeout_ms: self.failsafe_timeout,
            failsafe_action: self.failsafe,
            stall_timeout_ms: self.stall_timeout,
            protocol_version: self.protocol_version,
        };
        let model = LinkModel {
            baud: self.baud,
            loss: self.loss,
            corrupt_byte: self.corrupt,
            duplicate: self.duplicate,
            latency_ms: self.latency,
            jitter_ms: self.jitter,
            outages: self.outage.clone(),
        };
        let link = LinkConfig {
            speed: self.speed,
            uplink: model.clone(),
            downlink: model,
            seed: self.seed,
            wheels: self.odometry.true_geometry(&params),
        };
        Ok((firmware, link))
    }
}

/// Largest deviation of the true right-to-left wheel diameter ratio from 1 (10 %).
pub const MAX_DIAMETER_RATIO_ERROR: f64 = 0.1;
/// Largest relative error of the true track width (20 %).
pub const MAX_TRACK_WIDTH_ERROR: f64 = 0.2;

/// The two systematic errors of dead reckoning UMBmark measures, as the true geometry of an
/// emulated robot's wheels differs from the one the robot runs with (separately from the
/// random slip of `sim`). The truth is set at boot and stays: correcting the robot's
/// parameters changes what it believes, not its wheels.
#[derive(Debug, Clone, Copy, PartialEq, Args)]
pub struct OdometryErrors {
    /// True ratio of the right wheel's diameter to the left one's (mean diameter kept), within
    /// 1 ± 0.1; the robot believes its own parameters.
    #[arg(long, default_value_t = 1.0, value_parser = diameter_ratio)]
    pub diameter_ratio: f64,
    /// True track width over the robot's, minus 1, within ±0.2: 0.02 is 2 % wider.
    #[arg(long, default_value_t = 0.0, value_parser = track_width_error, allow_hyphen_values = true)]
    pub track_width_error: f64,
}

impl OdometryErrors {
    /// The true geometry of wheels with these errors, for a robot booted with `params`; `None`
    /// without errors (the truth is then what the robot believes).
    pub fn true_geometry(&self, params: &RobotParams) -> Option<Geometry> {
        (self.diameter_ratio != 1.0 || self.track_width_error != 0.0)
            .then(|| Geometry::of(params).with_errors(self.diameter_ratio, self.track_width_error))
    }
}

fn diameter_ratio(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(r) if (r - 1.0).abs() <= MAX_DIAMETER_RATIO_ERROR => Ok(r),
        _ => Err(format!(
            "`{text}` is not a diameter ratio within 1 ± {MAX_DIAMETER_RATIO_ERROR}"
        )),
    }
}

fn track_width_error(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(f) if f.abs() <= MAX_TRACK_WIDTH_ERROR => Ok(f),
        _ => Err(format!(
            "`{text}` is not a track width error within ±{MAX_TRACK_WIDTH_ERROR}"
        )),
    }
}

/// Names of every robot parameter, as used in overrides and JSON.
fn param_names() -> Vec<String> {
    match serde_json::to_value(RobotParams::default()) {
        Ok(serde_json::Value::Object(map)) => map.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// Applies `NAME=VALUE` overrides to `params` and validates the result.
pub fn apply_params(
    params: RobotParams,
    overrides: &[String],
) -> Result<RobotParams, OptionsError> {
    let mut value =
        serde_json::to_value(params).map_err(|e| OptionsError::ParamValue(e.to_string()))?;
    for item in overrides {
        let (name, raw) = item
            .split_once('=')
            .ok_or_else(|| OptionsError::ParamSyntax(item.clone()))?;
        let slot = value
            .get_mut(name.trim())
            .ok_or_else(|| OptionsError::UnknownParam {
                name: name.to_string(),
                known: param_names().join(", "),
            })?;
        let raw = raw.trim();
        *slot = serde_json::from_str(raw)
            .unwrap_or_else(|_| serde_json::Value::String(raw.to_string()));
        // Each override on its own, so that the error names it.
        serde_json::from_value::<RobotParams>(value.clone())
            .map_err(|e| OptionsError::ParamValue(format!("{} = {raw}: {e}", name.trim())))?;
    }
    let params: RobotParams =
        serde_json::from_value(value).map_err(|e| OptionsError::ParamValue(e.to_string()))?;
    params.validate()?;
    Ok(params)
}

fn probability(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => Err(format!("`{text}` is not a probability between 0 and 1")),
    }
}

fn outage(text: &str) -> Result<(u64, u64), String> {
    let parsed = text
        .split_once('-')
        .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)));
    match parsed {
        Some((from, to)) if from < to => Ok((from, to)),
        _ => Err(format!("`{text}` is not FROM-TO in ms with FROM < TO")),
    }
}

fn failsafe(text: &str) -> Result<FailsafeAction, String> {
    match text {
        "stop" => Ok(FailsafeAction::Stop),
        "continue" => Ok(FailsafeAction::Continue),
        _ => Err(format!("`{text}` is not `stop` or `continue`")),
    }
}

/// Parses `x,y,theta` (mm, mm, rad).
pub fn pose(text: &str) -> Result<Pose, String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("`{text}` is not x,y,theta"))?;
    match values[..] {
        [x, y, theta] if values.iter().all(|v| v.is_finite()) => Ok(Pose { x, y, theta }),
        _ => Err(format!(
            "`{text}` is not x,y,theta with three finite numbers"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_values_use_the_flag_names() {
        let o = EmulatorOptions::from_key_values(
            "speed=20, loss=0.1,outage=5000-8000,param=k1=0.03,telemetry_hz=200",
        )
        .unwrap();
        assert_eq!((o.speed, o.loss, o.telemetry_hz), (20.0, 0.1, 200));
        assert_eq!(o.outage, vec![(5000, 8000)]);
        let (firmware, link) = o.configs().unwrap();
        assert_eq!(firmware.params.k1, 0.03);
        assert_eq!(link.uplink.outages, vec![(5000, 8000)]);
        assert_eq!(link.wheels, None);
        assert_eq!(EmulatorOptions::default().speed, 1.0);
    }

    #[test]
    fn odometry_errors_are_keys_and_give_the_true_geometry() {
        let o = EmulatorOptions::from_key_values("diameter_ratio=1.005,track_width_error=-0.02")
            .unwrap();
        let (firmware, link) = o.configs().unwrap();
        let truth = link.wheels.unwrap();
        assert!(
            (truth.right_wheel_diameter_mm / truth.left_wheel_diameter_mm - 1.005).abs() < 1e-12
        );
        assert!(
            (truth.right_wheel_diameter_mm + truth.left_wheel_diameter_mm - 80.0).abs() < 1e-12
        );
        assert!((truth.track_width_mm - 54.0 * 0.98).abs() < 1e-12);
        // The robot believes its own parameters.
        assert_eq!(firmware.params.right_wheel_diameter, 40.0);
        for (bad, limit) in [
            ("diameter_ratio=1.2", "1 ± 0.1"),
            ("track_width_error=0.3", "±0.2"),
        ] {
            let error = EmulatorOptions::from_key_values(bad)
                .unwrap_err()
                .to_string();
            assert!(error.contains(limit), "{error}");
        }
    }

    #[test]
    fn bad_options_say_what_is_wrong() {
        assert!(
            EmulatorOptions::from_key_values("loss=2")
                .unwrap_err()
                .to_string()
                .contains("probability")
        );
        assert!(
            EmulatorOptions::from_key_values("nonsense=1")
                .unwrap_err()
                .to_string()
                .contains("nonsense")
        );
        assert!(
            EmulatorOptions::from_key_values("speed")
                .unwrap_err()
                .to_string()
                .contains("key=value")
        );
        let bad = EmulatorOptions::from_key_values("param=k9=1").unwrap();
        assert!(
            bad.configs()
                .unwrap_err()
                .to_string()
                .contains("unknown parameter `k9`")
        );
    }

    #[test]
    fn parameter_overrides_are_validated() {
        let p = apply_params(
            RobotParams::default(),
            &["v_max=60".into(), "increment=per_tick".into()],
        )
        .unwrap();
        assert_eq!(p.v_max, 60.0);
        assert!(
            apply_params(RobotParams::default(), &["v_max=-1".into()])
                .unwrap_err()
                .to_string()
                .contains("v_max")
        );
        assert!(
            apply_params(RobotParams::default(), &["k1=abc".into()])
                .unwrap_err()
                .to_string()
                .contains("bad parameter value: k1 = abc: invalid type")
        );
    }
}
