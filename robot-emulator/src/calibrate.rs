//! UMBmark without a person: the simulator drives the squares on wheels of a true geometry
//! unlike the robot's, the true end poses stand in for the tape measure, and the correction
//! of `waylink_host::umbmark` is applied and checked with a second UMBmark and with the
//! paper's rectangle (`robot-emulator calibrate`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use waylink_firmware::params::RobotParams;
use waylink_firmware::{Point, Pose};
use waylink_host::paths;
use waylink_host::umbmark::{
    self, Calibration, Direction, Geometry, MIN_RUNS_PER_DIRECTION, Run, UmbmarkError,
};

use crate::sim::{Realism, SimConfig, simulate};

/// Sides of the square `calibrate` accepts, mm.
pub const SIDE_RANGE_MM: std::ops::RangeInclusive<f64> = 100.0..=4000.0;
/// Most runs in each direction.
pub const MAX_RUNS_PER_DIRECTION: usize = 50;
/// Largest measurement noise, mm.
pub const MAX_MEASUREMENT_NOISE_MM: f64 = 20.0;

/// What to calibrate, and how the runs are measured.
#[derive(Debug, Clone)]
pub struct CalibrateConfig {
    /// The robot's parameters before the calibration.
    pub params: RobotParams,
    /// The wheels' true geometry.
    pub truth: Geometry,
    /// Side L of the square, mm.
    pub side_mm: f64,
    /// Runs in each direction.
    pub runs: usize,
    /// Each measured coordinate is off by a uniform draw in ±this, mm.
    pub measurement_noise_mm: f64,
    /// Random slip of the right and the left wheel (fractions of steps), as `sim`'s.
    pub slip: [f64; 2],
    /// Seed of the slip and the measurement noise.
    pub seed: u64,
}

/// Why a calibration cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrateError {
    /// The side is outside [`SIDE_RANGE_MM`].
    #[error("side {0} mm is outside 100 to 4000 mm")]
    Side(f64),
    /// The number of runs is outside its range.
    #[error(
        "{0} runs each way: UMBmark here takes {MIN_RUNS_PER_DIRECTION} to {MAX_RUNS_PER_DIRECTION}"
    )]
    Runs(usize),
    /// The measurement noise is outside its range.
    #[error("measurement noise {0} mm is outside 0 to {MAX_MEASUREMENT_NOISE_MM} mm")]
    Noise(f64),
    /// A slip fraction is outside [0, 1).
    #[error("slip {0} is not a fraction in [0, 1)")]
    Slip(f64),
    /// The runs could not be evaluated.
    #[error(transparent)]
    Umbmark(#[from] UmbmarkError),
}

/// The outcome: the estimate next to the truth, and what the correction achieved.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CalibrationReport {
    /// Estimated wheel diameter ratio error E_d.
    pub e_d: f64,
    /// Estimated track width error E_b.
    pub e_b: f64,
    /// The true E_d: the true right-to-left diameter ratio over the robot's.
    pub true_e_d: f64,
    /// The true E_b: the true track width over the robot's.
    pub true_e_b: f64,
    /// E_max,syst of the runs before the correction, mm.
    pub e_max_syst_before_mm: f64,
    /// E_max,syst of a fresh UMBmark after it, mm.
    pub e_max_syst_after_mm: f64,
    /// Average cross-track error of the paper's rectangle, scored on the true pose, before
    /// the correction, mm.
    pub rectangle_cross_track_before_mm: f64,
    /// The same after it, mm.
    pub rectangle_cross_track_after_mm: f64,
    /// The first UMBmark in full.
    pub before: Calibration,
    /// The second UMBmark, with the corrected geometry.
    pub after: Calibration,
}

impl CalibrateConfig {
    fn check(&self) -> Result<(), CalibrateError> {
        if !SIDE_RANGE_MM.contains(&self.side_mm) {
            return Err(CalibrateError::Side(self.side_mm));
        }
        if !(MIN_RUNS_PER_DIRECTION..=MAX_RUNS_PER_DIRECTION).contains(&self.runs) {
            return Err(CalibrateError::Runs(self.runs));
        }
        if !(0.0..=MAX_MEASUREMENT_NOISE_MM).contains(&self.measurement_noise_mm) {
            return Err(CalibrateError::Noise(self.measurement_noise_mm));
        }
        match self.slip.iter().find(|s| !(0.0..1.0).contains(*s)) {
            Some(&slip) => Err(CalibrateError::Slip(slip)),
            None => Ok(()),
        }
    }

    /// The realism of every run: the true wheels, the slip drawn from `seed`.
    fn realism(&self, seed: u64) -> Realism {
        Realism {
            slip_right: self.slip[0],
            slip_left: self.slip[1],
            wheels: Some(self.truth),
            seed,
            ..Realism::default()
        }
    }

    /// UMBmark on the simulator with `params`: the runs, clockwise then counter-clockwise,
    /// each from the paper's start, measured from the true end pose.
    fn runs(&self, params: &RobotParams, noise: &mut ChaCha8Rng) -> Vec<Run> {
        let start = SimConfig::default().start;
        let mut draw = |value: f64| {
            if self.measurement_noise_mm > 0.0 {
                value + noise.random_range(-self.measurement_noise_mm..=self.measurement_noise_mm)
            } else {
                value
            }
        };
        let mut runs = Vec::with_capacity(2 * self.runs);
        for direction in Direction::BOTH {
            let square = umbmark::square(start, self.side_mm, direction);
            for _ in 0..self.runs {
                let config = SimConfig {
                    params: *params,
                    start,
                    realism: self.realism(self.seed.wrapping_add(runs.len() as u64)),
                    objectives_only: true,
                    ..SimConfig::default()
                };
                let result = simulate(&square, &config);
                let at = |pose: Pose| {
                    umbmark::to_run_frame(
                        start,
                        Point {
                            x: pose.x,
                            y: pose.y,
                        },
                    )
                };
                let truth = at(result.final_true_pose);
                runs.push(Run {
                    direction,
                    measured: Point {
                        x: draw(truth.x),
                        y: draw(truth.y),
                    },
                    believed: at(result.final_pose),
                });
            }
        }
        runs
    }

    /// The paper's rectangle on the true wheels with `params`: its average cross-track
    /// error scored on the true pose, mm.
    fn rectangle(&self, params: &RobotParams) -> f64 {
        let config = SimConfig {
            params: *params,
            realism: self.realism(self.seed),
            ..SimConfig::default()
        };
        simulate(&paths::rectangle(), &config)
            .metrics
            .avg_cross_track_error_mm
    }
}

/// Runs UMBmark, applies its correction, and runs it again.
///
/// # Errors
///
/// A setting out of its range, or runs UMBmark refuses (an end point far off the square).
pub fn calibrate(config: &CalibrateConfig) -> Result<CalibrationReport, CalibrateError> {
    config.check()?;
    let mut noise = ChaCha8Rng::seed_from_u64(config.seed ^ 0x554d_424d);
    let side = config.side_mm;
    let current = Geometry::of(&config.params);
    let before = umbmark::evaluate(side, &config.runs(&config.params, &mut noise), current)?;
    let corrected = before.corrected.applied_to(config.params);
    let after = umbmark::evaluate(side, &config.runs(&corrected, &mut noise), before.corrected)?;
    let truth = config.truth;
    let ratio = |g: &Geometry| g.right_wheel_diameter_mm / g.left_wheel_diameter_mm;
    Ok(CalibrationReport {
        e_d: before.e_d,
        e_b: before.e_b,
        true_e_d: ratio(&truth) / ratio(&current),
        true_e_b: truth.track_width_mm / current.track_width_mm,
        e_max_syst_before_mm: before.e_max_syst_mm,
        e_max_syst_after_mm: after.e_max_syst_mm,
        rectangle_cross_track_before_mm: config.rectangle(&config.params),
        rectangle_cross_track_after_mm: config.rectangle(&corrected),
        before,
        after,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(ratio: f64, track_width_error: f64) -> CalibrateConfig {
        let params = RobotParams::default();
        CalibrateConfig {
            params,
            truth: Geometry::of(&params).with_errors(ratio, track_width_error),
            side_mm: 400.0,
            runs: 5,
            measurement_noise_mm: 0.0,
            slip: [0.0; 2],
            seed: 1,
        }
    }

    #[test]
    fn umbmark_recovers_both_errors_and_its_correction_cuts_the_error_tenfold() {
        let report = calibrate(&config(1.005, 0.02)).unwrap();
        assert!((report.true_e_d - 1.005).abs() < 1e-12, "{report:?}");
        assert!((report.true_e_b - 1.02).abs() < 1e-12, "{report:?}");
        assert!((report.e_d - report.true_e_d).abs() < 0.001, "{report:#?}");
        assert!((report.e_b - report.true_e_b).abs() < 0.005, "{report:#?}");
        assert!(
            report.e_max_syst_after_mm * 10.0 <= report.e_max_syst_before_mm,
            "{report:#?}"
        );
        // The paper's rectangle, scored against the true pose, tracks closer after.
        assert!(
            report.rectangle_cross_track_after_mm < report.rectangle_cross_track_before_mm,
            "{report:#?}"
        );
    }

    #[test]
    fn a_robot_without_errors_is_left_as_it_is() {
        let report = calibrate(&config(1.0, 0.0)).unwrap();
        assert!((report.e_d - 1.0).abs() < 2e-4, "{report:#?}");
        assert!((report.e_b - 1.0).abs() < 2e-3, "{report:#?}");
    }

    #[test]
    fn settings_out_of_range_are_refused_with_the_limit() {
        let bad = CalibrateConfig {
            runs: 1,
            ..config(1.0, 0.0)
        };
        assert_eq!(
            calibrate(&bad).unwrap_err().to_string(),
            "1 runs each way: UMBmark here takes 2 to 50"
        );
        let bad = CalibrateConfig {
            side_mm: 50.0,
            ..config(1.0, 0.0)
        };
        assert!(matches!(calibrate(&bad), Err(CalibrateError::Side(_))));
        let bad = CalibrateConfig {
            measurement_noise_mm: -1.0,
            ..config(1.0, 0.0)
        };
        assert!(matches!(calibrate(&bad), Err(CalibrateError::Noise(_))));
    }
}
