//! UMBmark (Borenstein and Feng, 1996): the two systematic errors of a differential drive's
//! dead reckoning, measured from a square driven clockwise and counter-clockwise, and the
//! wheel diameters and track width that correct them. Sans-IO: runs and measurements in,
//! numbers out; the daemon's procedure and the emulator's `calibrate` both compute here.
//!
//! # Frame and signs
//!
//! Every run is described in the frame it started in: the origin at the robot's start, +x
//! along its start heading, +y to its left, angles counter-clockwise positive. A
//! counter-clockwise ([`Direction::Ccw`]) square turns left at every corner, a clockwise one
//! turns right; both start along +x and end at the origin ([`square`]). With these
//! conventions the paper's equations hold with the paper's signs:
//!
//! - ε = measured − believed end point (eq U1), where believed is the robot's own dead-reckoned end
//!   (the commanded end, the origin, when not known);
//! - the centroid of each direction's ε, and r = its distance from the origin (eqs U2–U3), and
//!   E_max,syst = max(r_cw, r_ccw) (eq U4);
//! - α > 0: every 90° turn falls α short (a true track width larger than the robot's,
//!   E_b > 1);
//! - β > 0: every straight leg curves left by β (a right wheel larger than the robot
//!   believes, E_d > 1).
//!
//! To first order in α and β (derived leg by leg in docs/CONTROL.md, "Odometry calibration
//! (UMBmark)", whose numbering U1–U11 the comments below follow):
//! x_cw + x_ccw = −4Lα, x_cw − x_ccw = −4Lβ, y_cw − y_ccw = −4Lα, y_cw + y_ccw = −4Lβ.
//! The paper solves the x pair and checks with the y pair; here α and β are the mean of both
//! (the least-squares solution of all four), which halves the effect of measurement noise.
//!
//! E_d and E_b are relative to the geometry the robot ran with: E_d is the true ratio of the
//! right to the left wheel's distance per step over the ratio the robot used, E_b the true
//! track width over the one it used. With the nominal geometry they are the paper's factors.

use waylink_firmware::params::RobotParams;
use waylink_firmware::{Point, Pose};

/// Fewest runs in each direction [`evaluate`] accepts.
pub const MIN_RUNS_PER_DIRECTION: usize = 2;

/// A measured end point's error may be at most this fraction of the side L: beyond it the
/// first-order model no longer holds (about 7° of heading error), and the measurement is more
/// likely a mistake (a wrong unit, swapped axes) than an error of the odometry.
pub const MAX_END_ERROR_FRACTION: f64 = 0.25;

/// Which way a run drives around the square.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Clockwise: right turns.
    Cw,
    /// Counter-clockwise: left turns.
    Ccw,
}

impl Direction {
    /// Both directions, clockwise first, as the paper runs them.
    pub const BOTH: [Self; 2] = [Self::Cw, Self::Ccw];

    /// The sign of the turns: −1 clockwise, +1 counter-clockwise.
    fn turn_sign(self) -> f64 {
        match self {
            Self::Cw => -1.0,
            Self::Ccw => 1.0,
        }
    }
}

/// The UMBmark square of side `side_mm` driven from `start` in `direction`: five waypoints,
/// the start first and last, the first leg along the start heading.
pub fn square(start: Pose, side_mm: f64, direction: Direction) -> [Point; 5] {
    let corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)];
    let sign = direction.turn_sign();
    corners.map(|(forward, left)| {
        from_run_frame(
            start,
            Point {
                x: forward * side_mm,
                y: sign * left * side_mm,
            },
        )
    })
}

/// A point of the world frame in the frame of a run started at `start`.
pub fn to_run_frame(start: Pose, point: Point) -> Point {
    let (sin, cos) = start.theta.sin_cos();
    let (dx, dy) = (point.x - start.x, point.y - start.y);
    Point {
        x: cos * dx + sin * dy,
        y: -sin * dx + cos * dy,
    }
}

/// A point of the frame of a run started at `start` in the world frame.
pub fn from_run_frame(start: Pose, point: Point) -> Point {
    let (sin, cos) = start.theta.sin_cos();
    Point {
        x: start.x + cos * point.x - sin * point.y,
        y: start.y + sin * point.x + cos * point.y,
    }
}

/// One run around the square and where it ended, in the frame it started in, mm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Run {
    /// The way it drove.
    pub direction: Direction,
    /// Where it really stopped (the tape measure's).
    pub measured: Point,
    /// Where the robot's dead reckoning put its stop; the origin when unknown.
    pub believed: Point,
}

/// The geometry the robot's wheel-speed conversion and dead reckoning use, mm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Geometry {
    /// Effective diameter of the right wheel, mm.
    pub right_wheel_diameter_mm: f64,
    /// Effective diameter of the left wheel, mm.
    pub left_wheel_diameter_mm: f64,
    /// Effective track width (distance between the wheels' contact points), mm.
    pub track_width_mm: f64,
}

impl Geometry {
    /// The geometry `params` runs with.
    pub fn of(params: &RobotParams) -> Self {
        Self {
            right_wheel_diameter_mm: params.right_wheel_diameter,
            left_wheel_diameter_mm: params.left_wheel_diameter,
            track_width_mm: params.track_width,
        }
    }

    /// `params` with this geometry.
    pub fn applied_to(&self, params: RobotParams) -> RobotParams {
        RobotParams {
            right_wheel_diameter: self.right_wheel_diameter_mm,
            left_wheel_diameter: self.left_wheel_diameter_mm,
            track_width: self.track_width_mm,
            ..params
        }
    }

    /// This geometry with both systematic errors: the right wheel `diameter_ratio` times the
    /// left one (the mean diameter kept) and the track width `1 + track_width_error` times
    /// this one's. A ratio of 1 and an error of 0 give equal wheels of the mean diameter.
    pub fn with_errors(&self, diameter_ratio: f64, track_width_error: f64) -> Self {
        let mean = (self.right_wheel_diameter_mm + self.left_wheel_diameter_mm) / 2.0;
        Self {
            right_wheel_diameter_mm: 2.0 / (1.0 / diameter_ratio + 1.0) * mean,
            left_wheel_diameter_mm: 2.0 / (diameter_ratio + 1.0) * mean,
            track_width_mm: (1.0 + track_width_error) * self.track_width_mm,
        }
    }
}

/// The errors of one direction's runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Cluster {
    /// Runs in the cluster.
    pub runs: usize,
    /// Centroid of the end-point errors ε (eq U2), mm.
    pub centroid: Point,
    /// Distance of the centroid from the origin, r_c.g. (eq U3), mm.
    pub radius_mm: f64,
}

/// What UMBmark finds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// The clockwise runs.
    pub cw: Cluster,
    /// The counter-clockwise runs.
    pub ccw: Cluster,
    /// The UMBmark figure, max(r_cw, r_ccw) (eq U4), mm.
    pub e_max_syst_mm: f64,
    /// Turn error α: how far each 90° turn falls short, rad.
    pub alpha_rad: f64,
    /// Leg curvature error β: how far each straight leg turns left, rad.
    pub beta_rad: f64,
    /// Radius of the arc each straight leg drove, R = (L/2)/sin(β/2), mm; `None` for β = 0
    /// (a straight leg).
    pub leg_radius_mm: Option<f64>,
    /// Wheel diameter ratio error E_d = (R + b/2)/(R − b/2).
    pub e_d: f64,
    /// Track width error E_b = 90°/(90° − α).
    pub e_b: f64,
    /// The geometry the runs were driven with.
    pub current: Geometry,
    /// The geometry that corrects both errors: the right-to-left ratio multiplied by E_d with
    /// the mean diameter kept, the track width multiplied by E_b.
    pub corrected: Geometry,
}

/// Why runs cannot be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum UmbmarkError {
    /// Too few runs in one direction.
    #[error(
        "{direction:?} runs: {runs}, UMBmark needs at least {MIN_RUNS_PER_DIRECTION} in each direction"
    )]
    TooFewRuns {
        /// The direction short of runs.
        direction: Direction,
        /// Its runs.
        runs: usize,
    },
    /// A number is NaN or infinite.
    #[error("{what} is not a finite number")]
    NotFinite {
        /// Which input.
        what: String,
    },
    /// A length that must be positive is not.
    #[error("{what} is {value} mm, it must be above 0")]
    NotPositive {
        /// Which input.
        what: String,
        /// Its value, mm.
        value: f64,
    },
    /// A measurement lies implausibly far from where the robot believed it stopped.
    #[error(
        "run {run} ({direction:?}) ended {error_mm:.1} mm from where the robot believed it \
         stopped, more than {limit_mm:.1} mm (a quarter of the side): check the measurement"
    )]
    FarOffTheSquare {
        /// Index of the run in the input.
        run: usize,
        /// Its direction.
        direction: Direction,
        /// |ε|, mm.
        error_mm: f64,
        /// The limit, [`MAX_END_ERROR_FRACTION`] · L, mm.
        limit_mm: f64,
    },
}

fn finite(what: impl FnOnce() -> String, value: f64) -> Result<f64, UmbmarkError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(UmbmarkError::NotFinite { what: what() })
    }
}

fn positive(what: &str, value: f64) -> Result<f64, UmbmarkError> {
    finite(|| what.to_owned(), value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(UmbmarkError::NotPositive {
            what: what.to_owned(),
            value,
        })
    }
}

/// The end-point error ε of each run, checked.
fn end_errors(side_mm: f64, runs: &[Run]) -> Result<Vec<(Direction, Point)>, UmbmarkError> {
    let limit_mm = MAX_END_ERROR_FRACTION * side_mm;
    runs.iter()
        .enumerate()
        .map(|(index, run)| {
            let coordinates = [
                ("measured x", run.measured.x),
                ("measured y", run.measured.y),
                ("believed x", run.believed.x),
                ("believed y", run.believed.y),
            ];
            for (name, value) in coordinates {
                finite(|| format!("run {index}: {name}"), value)?;
            }
            let error = Point {
                x: run.measured.x - run.believed.x,
                y: run.measured.y - run.believed.y,
            };
            let error_mm = error.x.hypot(error.y);
            if error_mm > limit_mm {
                return Err(UmbmarkError::FarOffTheSquare {
                    run: index,
                    direction: run.direction,
                    error_mm,
                    limit_mm,
                });
            }
            Ok((run.direction, error))
        })
        .collect()
}

/// Eqs U1–U3: the centroid of one direction's errors and its distance from the origin.
fn cluster(errors: &[(Direction, Point)], direction: Direction) -> Result<Cluster, UmbmarkError> {
    let mine: Vec<Point> = errors
        .iter()
        .filter(|(d, _)| *d == direction)
        .map(|(_, e)| *e)
        .collect();
    if mine.len() < MIN_RUNS_PER_DIRECTION {
        return Err(UmbmarkError::TooFewRuns {
            direction,
            runs: mine.len(),
        });
    }
    let n = mine.len() as f64;
    let centroid = Point {
        x: mine.iter().map(|e| e.x).sum::<f64>() / n,
        y: mine.iter().map(|e| e.y).sum::<f64>() / n,
    };
    Ok(Cluster {
        runs: mine.len(),
        centroid,
        radius_mm: centroid.x.hypot(centroid.y),
    })
}

/// Evaluates UMBmark runs around squares of side `side_mm` driven with the `current`
/// geometry: the clusters, α, β, E_d, E_b and the corrected geometry.
///
/// # Errors
///
/// Fewer than [`MIN_RUNS_PER_DIRECTION`] runs in a direction, a number not finite, a length
/// not positive, or an end point farther than [`MAX_END_ERROR_FRACTION`] · L from where the
/// robot believed it stopped.
pub fn evaluate(
    side_mm: f64,
    runs: &[Run],
    current: Geometry,
) -> Result<Calibration, UmbmarkError> {
    let l = positive("the side L", side_mm)?;
    let d_r = positive("the right wheel diameter", current.right_wheel_diameter_mm)?;
    let d_l = positive("the left wheel diameter", current.left_wheel_diameter_mm)?;
    let b = positive("the track width", current.track_width_mm)?;
    let errors = end_errors(l, runs)?;
    let cw = cluster(&errors, Direction::Cw)?;
    let ccw = cluster(&errors, Direction::Ccw)?;
    // Eq U4.
    let e_max_syst_mm = cw.radius_mm.max(ccw.radius_mm);
    let (c, cc) = (cw.centroid, ccw.centroid);
    // Eqs U5–U6, the x and y estimates averaged.
    let alpha_rad = ((c.x + cc.x) + (c.y - cc.y)) / (2.0 * -4.0 * l);
    let beta_rad = ((c.x - cc.x) + (c.y + cc.y)) / (2.0 * -4.0 * l);
    // Eq U7: the leg's arc, chord L and angle β; as b/(2R) = b·sin(β/2)/L, β = 0 needs no case.
    let half_b_over_r = b * (beta_rad / 2.0).sin() / l;
    let leg_radius_mm = (beta_rad != 0.0).then(|| (l / 2.0) / (beta_rad / 2.0).sin());
    // Eq U8: E_d = (R + b/2)/(R − b/2).
    let e_d = (1.0 + half_b_over_r) / (1.0 - half_b_over_r);
    // Eq U9: E_b = 90°/(90° − α).
    let right_angle = core::f64::consts::FRAC_PI_2;
    let e_b = right_angle / (right_angle - alpha_rad);
    // Eq U10 (the paper's c_L = 2/(E_d + 1), c_R = 2/(1/E_d + 1)), from the ratio the robot used.
    // Eq U11: b_new = E_b · b.
    let corrected = current.with_errors(e_d * d_r / d_l, e_b - 1.0);
    Ok(Calibration {
        cw,
        ccw,
        e_max_syst_mm,
        alpha_rad,
        beta_rad,
        leg_radius_mm,
        e_d,
        e_b,
        current,
        corrected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOMINAL: Geometry = Geometry {
        right_wheel_diameter_mm: 41.0,
        left_wheel_diameter_mm: 41.0,
        track_width_mm: 53.0,
    };

    /// Where a robot with a right wheel `e_d` times the left one's (each leg an arc) and a true
    /// track width `e_b` times its own (each turn on the spot 90°/E_b) really ends a square of
    /// side `l` it believes it drove exactly, integrated leg by leg without approximation.
    fn true_end(l: f64, direction: Direction, e_d: f64, e_b: f64, b: f64) -> Point {
        // A leg believed straight: the wheels roll equal step counts, the right one e_d times
        // as far; mean distance l kept (the ratio, not the scale, is the error).
        let (s_r, s_l) = (2.0 * l * e_d / (e_d + 1.0), 2.0 * l / (e_d + 1.0));
        let true_b = e_b * b;
        let turn = (s_r - s_l) / true_b;
        let sign = direction.turn_sign();
        let (mut x, mut y, mut theta) = (0.0f64, 0.0f64, 0.0f64);
        for leg in 0..4 {
            let mean = (s_r + s_l) / 2.0;
            let chord = if turn == 0.0 {
                mean
            } else {
                2.0 * mean / turn * (turn / 2.0).sin()
            };
            x += chord * (theta + turn / 2.0).cos();
            y += chord * (theta + turn / 2.0).sin();
            theta += turn;
            if leg < 3 {
                theta += sign * core::f64::consts::FRAC_PI_2 / e_b;
            }
        }
        Point { x, y }
    }

    fn runs(e_d: f64, e_b: f64, n: usize) -> Vec<Run> {
        Direction::BOTH
            .iter()
            .flat_map(|&direction| {
                (0..n).map(move |_| Run {
                    direction,
                    measured: true_end(400.0, direction, e_d, e_b, NOMINAL.track_width_mm),
                    believed: Point { x: 0.0, y: 0.0 },
                })
            })
            .collect()
    }

    #[test]
    fn a_perfect_robot_needs_no_correction() {
        let result = evaluate(400.0, &runs(1.0, 1.0, 5), NOMINAL).unwrap();
        assert!(result.e_max_syst_mm < 1e-9, "{result:?}");
        assert!((result.e_d - 1.0).abs() < 1e-12 && (result.e_b - 1.0).abs() < 1e-12);
        let corrected = result.corrected;
        assert!((corrected.track_width_mm - 53.0).abs() < 1e-9);
        assert!((corrected.right_wheel_diameter_mm - 41.0).abs() < 1e-9);
    }

    #[test]
    fn known_errors_are_recovered_from_synthetic_squares() {
        for (e_d, e_b) in [
            (1.005, 1.02),
            (0.995, 0.98),
            (1.002, 1.0),
            (1.0, 1.01),
            (0.998, 1.015),
        ] {
            let result = evaluate(400.0, &runs(e_d, e_b, 5), NOMINAL).unwrap();
            assert!((result.e_d - e_d).abs() < 2e-4, "{e_d} {e_b}: {result:?}");
            assert!((result.e_b - e_b).abs() < 1e-3, "{e_d} {e_b}: {result:?}");
            let c = result.corrected;
            assert!(
                (c.right_wheel_diameter_mm / c.left_wheel_diameter_mm - e_d).abs() < 2e-4,
                "{c:?}"
            );
            // The mean diameter is kept.
            let mean = (c.right_wheel_diameter_mm + c.left_wheel_diameter_mm) / 2.0;
            assert!((mean - 41.0).abs() < 1e-9);
            assert!((c.track_width_mm - 53.0 * e_b).abs() < 0.06, "{c:?}");
        }
    }

    #[test]
    fn the_signs_follow_the_paper() {
        // A right wheel larger: legs curve left, β > 0; a track width larger: turns fall
        // short, α > 0.
        let result = evaluate(400.0, &runs(1.005, 1.0, 2), NOMINAL).unwrap();
        assert!(result.beta_rad > 0.0, "{result:?}");
        assert!(
            result.alpha_rad.abs() < 0.02 * result.beta_rad,
            "{result:?}"
        );
        assert!(result.leg_radius_mm.unwrap() > 0.0);
        let result = evaluate(400.0, &runs(1.0, 1.02, 2), NOMINAL).unwrap();
        assert!(
            result.alpha_rad > 0.0 && result.beta_rad.abs() < 1e-9,
            "{result:?}"
        );
        assert_eq!(result.leg_radius_mm, None);
        // x_cw + x_ccw = −4Lα, to first order (the y pair is off the other way at second).
        let sum = result.cw.centroid.x + result.ccw.centroid.x;
        assert!(sum < 0.0);
        assert!((sum / (-4.0 * 400.0) - result.alpha_rad).abs() < 0.1 * result.alpha_rad);
    }

    #[test]
    fn a_correction_from_a_corrected_robot_composes() {
        // The robot already runs with a ratio of 1.003; the truth is 1.005.
        let current = Geometry {
            right_wheel_diameter_mm: 41.0 * 2.0 * 1.003 / 2.003,
            left_wheel_diameter_mm: 41.0 * 2.0 / 2.003,
            track_width_mm: 53.0,
        };
        let residual = 1.005 / 1.003;
        let result = evaluate(400.0, &runs(residual, 1.0, 3), current).unwrap();
        let c = result.corrected;
        assert!((result.e_d - residual).abs() < 2e-4);
        assert!((c.right_wheel_diameter_mm / c.left_wheel_diameter_mm - 1.005).abs() < 2e-4);
    }

    #[test]
    fn the_believed_end_point_is_subtracted() {
        let mut shifted = runs(1.004, 1.01, 3);
        for run in &mut shifted {
            run.measured.x += 7.0;
            run.believed.x += 7.0;
            run.measured.y -= 3.0;
            run.believed.y -= 3.0;
        }
        let plain = evaluate(400.0, &runs(1.004, 1.01, 3), NOMINAL).unwrap();
        let result = evaluate(400.0, &shifted, NOMINAL).unwrap();
        assert!((plain.e_d - result.e_d).abs() < 1e-12 && (plain.e_b - result.e_b).abs() < 1e-12);
    }

    #[test]
    fn e_max_syst_is_the_farther_centroid() {
        let mut all = runs(1.0, 1.0, 2);
        all[0].measured = Point { x: 3.0, y: 4.0 };
        all[1].measured = Point { x: 3.0, y: 4.0 };
        all[2].measured = Point { x: -1.0, y: 0.0 };
        all[3].measured = Point { x: 1.0, y: 2.0 };
        let result = evaluate(400.0, &all, NOMINAL).unwrap();
        assert_eq!(result.cw.centroid, Point { x: 3.0, y: 4.0 });
        assert_eq!(result.ccw.centroid, Point { x: 0.0, y: 1.0 });
        assert_eq!((result.cw.radius_mm, result.ccw.radius_mm), (5.0, 1.0));
        assert_eq!(result.e_max_syst_mm, 5.0);
        assert_eq!((result.cw.runs, result.ccw.runs), (2, 2));
    }

    #[test]
    fn too_few_runs_are_refused() {
        let all = runs(1.0, 1.0, 2);
        let error = evaluate(400.0, &all[..3], NOMINAL).unwrap_err();
        assert_eq!(
            error,
            UmbmarkError::TooFewRuns {
                direction: Direction::Ccw,
                runs: 1
            }
        );
        assert!(error.to_string().contains("at least 2"), "{error}");
        assert!(matches!(
            evaluate(400.0, &[], NOMINAL),
            Err(UmbmarkError::TooFewRuns {
                direction: Direction::Cw,
                runs: 0
            })
        ));
    }

    #[test]
    fn a_measurement_far_off_the_square_is_refused_with_the_limit() {
        let mut all = runs(1.0, 1.0, 2);
        all[3].measured = Point { x: 0.0, y: 101.0 };
        let error = evaluate(400.0, &all, NOMINAL).unwrap_err();
        assert_eq!(
            error,
            UmbmarkError::FarOffTheSquare {
                run: 3,
                direction: Direction::Ccw,
                error_mm: 101.0,
                limit_mm: 100.0
            }
        );
        assert!(error.to_string().contains("100.0 mm"), "{error}");
        all[3].measured.y = 100.0;
        assert!(evaluate(400.0, &all, NOMINAL).is_ok());
    }

    #[test]
    fn non_finite_and_non_positive_input_is_refused() {
        let mut all = runs(1.0, 1.0, 2);
        all[1].measured.x = f64::NAN;
        let error = evaluate(400.0, &all, NOMINAL).unwrap_err();
        assert_eq!(
            error.to_string(),
            "run 1: measured x is not a finite number"
        );
        let all = runs(1.0, 1.0, 2);
        assert!(matches!(
            evaluate(f64::INFINITY, &all, NOMINAL),
            Err(UmbmarkError::NotFinite { .. })
        ));
        assert!(matches!(
            evaluate(0.0, &all, NOMINAL),
            Err(UmbmarkError::NotPositive { .. })
        ));
        let bad = Geometry {
            track_width_mm: -1.0,
            ..NOMINAL
        };
        let error = evaluate(400.0, &all, bad).unwrap_err();
        assert_eq!(
            error.to_string(),
            "the track width is -1 mm, it must be above 0"
        );
    }

    #[test]
    fn the_square_starts_along_the_heading_and_turns_its_way() {
        let start = Pose {
            x: 100.0,
            y: 50.0,
            theta: core::f64::consts::FRAC_PI_2,
        };
        let close = |a: Point, x: f64, y: f64| (a.x - x).abs() < 1e-9 && (a.y - y).abs() < 1e-9;
        let ccw = square(start, 400.0, Direction::Ccw);
        assert!(close(ccw[0], 100.0, 50.0) && close(ccw[1], 100.0, 450.0));
        assert!(close(ccw[2], -300.0, 450.0) && close(ccw[4], 100.0, 50.0));
        let cw = square(start, 400.0, Direction::Cw);
        assert!(close(cw[2], 500.0, 450.0));
        for p in cw {
            let back = from_run_frame(start, to_run_frame(start, p));
            assert!(close(back, p.x, p.y));
        }
        assert!(close(to_run_frame(start, cw[1]), 400.0, 0.0));
        assert!(close(to_run_frame(start, cw[2]), 400.0, -400.0));
    }
}
