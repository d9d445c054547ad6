//! The simulator: drives a waypoint path from a start pose to completion (or a stall, or a
//! time limit)
//! as fast as the CPU allows and scores the run with the paper's metrics.
//!
//! Without realism options the dead-reckoned pose is the true pose, as in the paper's
//! simulation. With [`Realism`], a separate true pose loses a fraction of each wheel's steps
//! (slip), may roll on wheels of another geometry than the robot believes (UMBmark's
//! systematic errors) and may start away from where the robot believes it is; the metrics then
//! score the true pose, as the paper's overhead camera did.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use waylink_firmware::control::{Drive, Odometry, Stall, StallDetector, Waypoints};
use waylink_firmware::metrics::{MetricsSummary, Segment, TrackingMetrics};
use waylink_firmware::params::{RobotParams, StepRates};
use waylink_firmware::robot::DEFAULT_STALL_TIMEOUT_MS;
use waylink_firmware::{Point, Pose};
use waylink_host::umbmark::Geometry;

/// Optional realism, off by default.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Realism {
    /// Fraction of right-wheel steps that slip (do not move the true pose), 0 to 1.
    pub slip_right: f64,
    /// Fraction of left-wheel steps that slip, 0 to 1.
    pub slip_left: f64,
    /// The true start pose minus the believed one (x mm, y mm, θ rad).
    pub start_error: Pose,
    /// The wheels' true geometry, when it is not the one the robot runs with: unequal wheel
    /// diameters and another track width (UMBmark's systematic errors).
    pub wheels: Option<Geometry>,
    /// Seed of the slip draws.
    pub seed: u64,
}

impl Realism {
    fn is_ideal(&self) -> bool {
        *self
            == Self {
                seed: self.seed,
                ..Self::default()
            }
    }
}

/// What to simulate.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// Robot and controller parameters.
    pub params: RobotParams,
    /// The believed start pose.
    pub start: Pose,
    /// Stop after this much simulated time, s.
    pub time_limit_s: f64,
    /// Optional slip and start-pose error.
    pub realism: Realism,
    /// Record a trajectory sample every this many periods (0: none).
    pub record_every: u32,
    /// Simulated time without progress toward the target after which the run ends stalled,
    /// ms (0: never), as the firmware's.
    pub stall_timeout_ms: u32,
    /// Run every stepper tick as a board does ([`Drive::run_period_observed`]) instead of
    /// only the ticks with a step ([`Drive::run_period_stepped`]): the same result bit for
    /// bit, more slowly; the reference the default is checked against.
    pub tick_by_tick: bool,
    /// Score only what the tuner reads: the paper's metrics (cross-track, velocity and
    /// measured velocity errors) and the waypoints reached. The distance to the whole path,
    /// the distance driven and the 100 ms window are then not kept and read 0.
    pub objectives_only: bool,
}

impl Default for SimConfig {
    /// The paper's robot at (200, 200, 0), 600 s limit, ideal, no recording, the firmware's
    /// 5 s stall timeout, event-driven, every metric kept.
    fn default() -> Self {
        Self {
            params: RobotParams::default(),
            start: Pose {
                x: 200.0,
                y: 200.0,
                theta: 0.0,
            },
            time_limit_s: 600.0,
            realism: Realism::default(),
            record_every: 0,
            stall_timeout_ms: DEFAULT_STALL_TIMEOUT_MS,
            tick_by_tick: false,
            objectives_only: false,
        }
    }
}

/// One recorded period.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TrajectorySample {
    /// Time at the start of the period, s.
    pub t: f64,
    /// Dead-reckoned pose.
    pub pose: Pose,
    /// True pose (equal to `pose` without realism).
    pub true_pose: Pose,
    /// Commanded linear velocity driving the motors this period (computed `command_delay`
    /// periods earlier), mm/s.
    pub v_cmd: f64,
    /// Commanded angular velocity driving the motors this period, rad/s.
    pub omega_cmd: f64,
    /// Linear velocity measured from the period's steps, mm/s.
    pub v_meas: f64,
    /// Linear velocity measured from steps over the last 100 ms (over the periods so far
    /// during the first 100 ms), mm/s.
    pub v_meas_100ms: f64,
    /// Target index.
    pub target: usize,
}

/// The outcome of a simulated run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimResult {
    /// Tracking metrics (of the true pose).
    #[serde(flatten)]
    pub metrics: MetricsSummary,
    /// Average |v − v_r| of the velocity measured from steps over 100 ms windows, mm/s.
    pub avg_measured_velocity_error_100ms_mm_s: f64,
    /// Simulated time until completion (or the limit), s.
    pub duration_s: f64,
    /// Distance driven by the true pose, mm.
    pub path_length_mm: f64,
    /// Length of the reference polyline, mm.
    pub reference_length_mm: f64,
    /// True if the last waypoint was reached.
    pub reached_all_waypoints: bool,
    /// The stall that ended the run, if one did.
    pub stalled: Option<Stall>,
    /// Targets reached (the start P_w0 not counted).
    pub waypoints_reached: usize,
    /// Stepper ticks simulated.
    pub ticks: u64,
    /// Final dead-reckoned pose.
    pub final_pose: Pose,
    /// Final true pose.
    pub final_true_pose: Pose,
    /// Recorded periods, if asked for.
    #[serde(skip)]
    pub trajectory: Vec<TrajectorySample>,
}

/// Length of a polyline, mm.
pub fn polyline_length(path: &[Point]) -> f64 {
    path.windows(2)
        .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
        .sum()
}

/// Where a path's run starts: its first waypoint P_w0, heading toward the second (the
/// robot's own dead-reckoned start when it runs the mission from there).
///
/// # Panics
///
/// If `path` has fewer than two waypoints (every valid path has more).
pub fn path_start(path: &[Point]) -> Pose {
    let (from, to) = (path[0], path[1]);
    Pose {
        x: from.x,
        y: from.y,
        theta: (to.y - from.y).atan2(to.x - from.x),
    }
}

/// A path with its segments computed once for the run's samples (the metrics measure against
/// them every period).
struct PreparedPath<'a> {
    points: &'a [Point],
    segments: Vec<Segment>,
}

impl<'a> PreparedPath<'a> {
    fn new(points: &'a [Point]) -> Self {
        Self {
            points,
            segments: points
                .windows(2)
                .map(|pair| Segment::new(pair[0], pair[1]))
                .collect(),
        }
    }
}

impl Waypoints for PreparedPath<'_> {
    fn count(&self) -> usize {
        self.points.len()
    }

    fn waypoint(&self, index: usize) -> Option<Point> {
        self.points.get(index).copied()
    }

    fn kept_segments(&self) -> Option<&[Segment]> {
        Some(&self.segments)
    }
}

/// `x.round() as u64`, for the clock of every period without the library call or a
/// saturating conversion. For 0 ≤ x < 2⁵², `x + 2⁵²` lies where the doubles are the integers
/// (up to 2⁵³), so the addition rounds x to an integer, half to even, and the bits above 2⁵²'s
/// hold it. `(x + 2⁵²) − 2⁵²` and its difference with x are exact (Sterbenz), so a tie
/// rounded down shows as −0.5 and is rounded up instead: half away from zero, as `round`.
#[inline]
fn round_to_u64(x: f64) -> u64 {
    const TWO_52: f64 = 4_503_599_627_370_496.0;
    if (0.0..TWO_52).contains(&x) {
        let shifted = x + TWO_52;
        let whole = shifted.to_bits() - TWO_52.to_bits();
        whole + u64::from(shifted - TWO_52 - x == -0.5)
    } else {
        x.round() as u64
    }
}

/// Control periods in the 100 ms measured-velocity window.
const WINDOW_PERIODS: usize = 20;

/// Runs `path` (P_w0 first) to completion or the time limit.
pub fn simulate(path: &[Point], config: &SimConfig) -> SimResult {
    let prepared = PreparedPath::new(path);
    let params = &config.params;
    let period = params.period();
    let max_periods = (config.time_limit_s / period).ceil() as u64;
    let mut drive = Drive::new(*params, config.start);
    let realism = config.realism;
    let ideal = realism.is_ideal();
    let true_start = Pose {
        x: config.start.x + realism.start_error.x,
        y: config.start.y + realism.start_error.y,
        theta: config.start.theta + realism.start_error.theta,
    };
    let true_params = realism
        .wheels
        .map_or(*params, |wheels| wheels.applied_to(*params));
    let mut truth = Odometry::new(&true_params, true_start);
    let mut rng = ChaCha8Rng::seed_from_u64(realism.seed);
    let full = !config.objectives_only;
    let mut metrics = if full {
        TrackingMetrics::new()
    } else {
        TrackingMetrics::without_path_distance()
    };
    let rates = StepRates::of(params);
    // Each wheel's steps in the window's periods, and their sums.
    let mut window = [[0i32; 2]; WINDOW_PERIODS];
    // The window's slot of this period: periods % WINDOW_PERIODS, without the division.
    let mut slot = 0;
    let (mut window_sum, mut window_error_sum, mut window_samples) = ([0i32; 2], 0.0, 0u64);
    let mut trajectory = Vec::new();
    let mut driven = 0.0;
    let mut periods = 0u64;
    // (periods + 1) as f64, counted in f64 (exact below 2⁵³) to spare the conversion.
    let mut periods_ended = 1.0f64;
    let mut completed = false;
    let mut stalled = None;
    let mut stall = StallDetector::new(u64::from(config.stall_timeout_ms));
    let mut target = 1;
    while periods < max_periods {
        let before = truth.pose();
        // Slip draws only for ticks with a step, so the tick-by-tick loop (which also passes
        // the ticks without one) and the event-driven one draw the same numbers.
        let slip = |right: i32, left: i32| {
            let keep = |step: i32, slip: f64, rng: &mut ChaCha8Rng| {
                if step != 0 && rng.random_bool(slip) {
                    0
                } else {
                    step
                }
            };
            let right = keep(right, realism.slip_right, &mut rng);
            let left = keep(left, realism.slip_left, &mut rng);
            truth.step(right, left);
        };
        let report = match (ideal, config.tick_by_tick) {
            (true, false) => drive.run_period(&prepared),
            (true, true) => drive.run_period_observed(&prepared, |_, _| {}),
            (false, false) => drive.run_period_stepped(&prepared, slip),
            (false, true) => drive.run_period_observed(&prepared, slip),
        };
        target = report.target;
        if report.completed {
            completed = true;
            break;
        }
        if let Some(error) = report.error {
            let now_ms = round_to_u64(periods_ended * period * 1000.0);
            stalled = stall.observe(now_ms, report.target, &error);
        }
        let sample_pose = if ideal { report.pose } else { before };
        let v_meas = rates.linear(report.steps);
        let mut v_window = 0.0;
        if full {
            for wheel in 0..2 {
                window_sum[wheel] += report.steps[wheel] - window[slot][wheel];
            }
            window[slot] = report.steps;
            slot = if slot + 1 == WINDOW_PERIODS {
                0
            } else {
                slot + 1
            };
            // The window fills over the first 100 ms: until then it averages the periods so
            // far.
            let filled = (periods + 1).min(WINDOW_PERIODS as u64) as f64;
            v_window = rates.linear(window_sum) / filled;
            window_error_sum += (v_window - params.v_r).abs();
            window_samples += 1;
        }
        let position = Point {
            x: sample_pose.x,
            y: sample_pose.y,
        };
        metrics.add(
            position,
            &prepared,
            report.target,
            report.applied.v,
            Some(v_meas),
            params.v_r,
        );
        if config.record_every > 0 && periods.is_multiple_of(u64::from(config.record_every)) {
            trajectory.push(TrajectorySample {
                t: periods as f64 * period,
                pose: report.pose,
                true_pose: sample_pose,
                v_cmd: report.applied.v,
                omega_cmd: report.applied.omega,
                v_meas,
                v_meas_100ms: v_window,
                target: report.target,
            });
        }
        if full {
            let after = if ideal { drive.pose() } else { truth.pose() };
            driven += (after.x - sample_pose.x).hypot(after.y - sample_pose.y);
        }
        periods += 1;
        periods_ended += 1.0;
        if stalled.is_some() {
            break;
        }
    }
    let final_pose = drive.pose();
    SimResult {
        metrics: metrics.summary(),
        avg_measured_velocity_error_100ms_mm_s: window_error_sum / window_samples.max(1) as f64,
        duration_s: periods as f64 * period,
        path_length_mm: driven,
        reference_length_mm: polyline_length(path),
        reached_all_waypoints: completed,
        stalled,
        waypoints_reached: target.min(path.len()).saturating_sub(1),
        ticks: periods * u64::from(params.ticks_per_period),
        final_pose,
        final_true_pose: if ideal { final_pose } else { truth.pose() },
        trajectory,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use waylink_host::paths;

    #[test]
    fn rounding_the_clock_is_rounding() {
        let mut draw = ChaCha8Rng::seed_from_u64(5);
        let mut values: Vec<f64> = (0..100_000)
            .map(|_| draw.random_range(0.0..1e7))
            .chain((0..1000).map(|n| f64::from(n) * 0.5))
            .collect();
        let half = 0.5f64;
        values.extend([
            0.0,
            -0.0,
            f64::from_bits(half.to_bits() - 1),
            half,
            f64::from_bits(half.to_bits() + 1),
            2.5,
            4_503_599_627_370_494.5,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            1e300,
            -3.0,
            f64::NAN,
        ]);
        for x in values {
            assert_eq!(round_to_u64(x), x.round() as u64, "{x}");
        }
    }

    #[test]
    fn rectangle_with_the_papers_gains_reaches_every_waypoint_below_the_experiment() {
        let result = simulate(&paths::rectangle(), &SimConfig::default());
        assert!(result.reached_all_waypoints);
        assert_eq!(result.waypoints_reached, 4);
        // The experiment (with slip) measured 6.75 mm and 2.91 mm/s.
        assert!(result.metrics.avg_cross_track_error_mm < 6.75, "{result:?}");
        assert!(result.metrics.avg_velocity_error_mm_s < 6.0, "{result:?}");
        // ~1400 mm at ~40 mm/s, plus the corners.
        assert!((30.0..60.0).contains(&result.duration_s), "{result:?}");
    }

    #[test]
    fn simulation_is_deterministic() {
        let config = SimConfig {
            realism: Realism {
                slip_right: 0.05,
                slip_left: 0.02,
                seed: 9,
                ..Realism::default()
            },
            ..SimConfig::default()
        };
        assert_eq!(
            simulate(&paths::trapezoid(), &config),
            simulate(&paths::trapezoid(), &config)
        );
    }

    #[test]
    fn slip_separates_the_true_pose_and_raises_the_error() {
        let ideal = simulate(&paths::rectangle(), &SimConfig::default());
        let config = SimConfig {
            realism: Realism {
                slip_right: 0.04,
                slip_left: 0.0,
                seed: 1,
                ..Realism::default()
            },
            ..SimConfig::default()
        };
        let slipping = simulate(&paths::rectangle(), &config);
        assert_ne!(slipping.final_pose, slipping.final_true_pose);
        assert!(slipping.metrics.avg_cross_track_error_mm > ideal.metrics.avg_cross_track_error_mm);
    }

    #[test]
    fn true_wheels_of_another_geometry_move_the_true_pose_alone() {
        let ideal = simulate(&paths::rectangle(), &SimConfig::default());
        let nominal = Geometry::of(&RobotParams::default());
        for (ratio, track) in [(1.005, 0.0), (1.0, 0.02)] {
            let config = SimConfig {
                realism: Realism {
                    wheels: Some(nominal.with_errors(ratio, track)),
                    ..Realism::default()
                },
                ..SimConfig::default()
            };
            let result = simulate(&paths::rectangle(), &config);
            // The robot drives as it believes, bit for bit; the wheels take it elsewhere.
            assert_eq!(result.final_pose, ideal.final_pose);
            assert_eq!(result.ticks, ideal.ticks);
            let off = (result.final_true_pose.x - result.final_pose.x)
                .hypot(result.final_true_pose.y - result.final_pose.y);
            assert!(off > 5.0, "{ratio} {track}: {result:?}");
        }
        // Without errors the true geometry is the believed one, bit for bit.
        let config = SimConfig {
            realism: Realism {
                wheels: Some(nominal.with_errors(1.0, 0.0)),
                ..Realism::default()
            },
            ..SimConfig::default()
        };
        let same = simulate(&paths::rectangle(), &config);
        assert_eq!(same.final_true_pose, ideal.final_true_pose);
        assert_eq!(same.metrics, ideal.metrics);
    }

    #[test]
    fn time_limit_stops_an_unfinished_run() {
        let config = SimConfig {
            time_limit_s: 2.0,
            ..SimConfig::default()
        };
        let result = simulate(&paths::rectangle(), &config);
        assert!(!result.reached_all_waypoints);
        assert_eq!(result.ticks, 2000);
        assert!((result.duration_s - 2.0).abs() < 1e-9);
    }

    #[test]
    fn a_target_exactly_behind_the_robot_ends_the_run_stalled() {
        let path = [(200.0, 200.0), (400.0, 200.0), (200.0, 200.0)].map(|(x, y)| Point { x, y });
        let result = simulate(&path, &SimConfig::default());
        assert!(!result.reached_all_waypoints);
        assert_eq!(result.waypoints_reached, 1);
        // About 4.7 s to the turn and 5 s standing there, not the 600 s limit.
        assert!((9.0..12.0).contains(&result.duration_s), "{result:?}");
        assert!((result.final_pose.x - 373.3).abs() < 1.0, "{result:?}");
        let stall = result.stalled.unwrap();
        assert_eq!((stall.target, stall.stalled_ms), (2, 5000));
    }

    #[test]
    fn trajectory_recording_samples_every_n_periods() {
        let config = SimConfig {
            time_limit_s: 1.0,
            record_every: 10,
            ..SimConfig::default()
        };
        let result = simulate(&paths::rectangle(), &config);
        assert_eq!(result.trajectory.len(), 20);
        assert!((result.trajectory[1].t - 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_path_starts_at_its_first_waypoint_heading_for_the_second() {
        let path = [(900.0, -50.0), (900.0, 250.0), (600.0, 250.0)].map(|(x, y)| Point { x, y });
        let start = path_start(&path);
        assert_eq!((start.x, start.y), (900.0, -50.0));
        assert!((start.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        // The paper's paths keep the paper's start.
        for path in [paths::rectangle(), paths::trapezoid()] {
            assert_eq!(path_start(&path), SimConfig::default().start);
        }
        // A shifted rectangle run from its own start scores as the rectangle does.
        let shifted: Vec<Point> = paths::rectangle()
            .iter()
            .map(|p| Point {
                x: p.x + 512.0,
                y: p.y - 256.0,
            })
            .collect();
        let config = SimConfig {
            start: path_start(&shifted),
            ..SimConfig::default()
        };
        let moved = simulate(&shifted, &config);
        let paper = simulate(&paths::rectangle(), &SimConfig::default());
        assert!(moved.reached_all_waypoints);
        assert_eq!(moved.ticks, paper.ticks);
        let (a, b) = (moved.metrics, paper.metrics);
        assert!((a.avg_cross_track_error_mm - b.avg_cross_track_error_mm).abs() < 1e-6);
    }

    /// The paper's rectangle with every period recorded, and v_r.
    fn recorded_rectangle() -> (SimResult, f64) {
        let config = SimConfig {
            record_every: 1,
            ..SimConfig::default()
        };
        (simulate(&paths::rectangle(), &config), config.params.v_r)
    }

    #[test]
    fn the_velocity_error_scores_the_command_applied_in_each_period() {
        let (result, v_r) = recorded_rectangle();
        let samples = &result.trajectory;
        assert_eq!(samples.len() as u64, result.metrics.samples);
        // With one period of command delay nothing drives the motors in the first period.
        assert_eq!(samples[0].v_cmd, 0.0);
        let mean =
            samples.iter().map(|s| (s.v_cmd - v_r).abs()).sum::<f64>() / samples.len() as f64;
        assert!((mean - result.metrics.avg_velocity_error_mm_s).abs() < 1e-9);
    }

    #[test]
    fn the_100_ms_window_scores_every_period_from_the_first() {
        let (result, v_r) = recorded_rectangle();
        let samples = &result.trajectory;
        // The first window holds one period: the period's own measurement.
        assert_eq!(samples[0].v_meas_100ms, samples[0].v_meas);
        // Then the periods so far, up to the last 20.
        for n in [2usize, 7, 20, 21, 300] {
            let window = &samples[n.saturating_sub(20)..n];
            let mean = window.iter().map(|s| s.v_meas).sum::<f64>() / window.len() as f64;
            assert!(
                (samples[n - 1].v_meas_100ms - mean).abs() < 1e-9,
                "period {n}"
            );
        }
        let average = samples
            .iter()
            .map(|s| (s.v_meas_100ms - v_r).abs())
            .sum::<f64>()
            / samples.len() as f64;
        assert!((average - result.avg_measured_velocity_error_100ms_mm_s).abs() < 1e-9);
    }

    /// Slip on both wheels and a start error: the realistic case of the bit-for-bit tests.
    fn slip_with_start_error() -> Realism {
        Realism {
            slip_right: 0.04,
            slip_left: 0.01,
            start_error: Pose {
                x: 5.0,
                y: -3.0,
                theta: 0.05,
            },
            seed: 7,
            wheels: None,
        }
    }

    #[test]
    fn the_event_driven_loop_gives_the_tick_by_tick_result_bit_for_bit() {
        let csv = "x,y\n100,100\n180,260\n260,100\n340,260\n420,100\n500,260\n";
        let zigzag = paths::parse_csv(csv).unwrap();
        let stall = [(200.0, 200.0), (400.0, 200.0), (200.0, 200.0)].map(|(x, y)| Point { x, y });
        let per_tick = RobotParams {
            increment: waylink_firmware::params::IncrementMode::PerTick,
            ..RobotParams::default()
        };
        let slow_loop = RobotParams {
            ticks_per_period: 10,
            command_delay: 0,
            ..RobotParams::default()
        };
        let slip = slip_with_start_error();
        let cases: Vec<(&str, Vec<Point>, RobotParams, Realism)> = vec![
            (
                "rectangle",
                paths::rectangle(),
                RobotParams::default(),
                Realism::default(),
            ),
            (
                "trapezoid",
                paths::trapezoid(),
                RobotParams::default(),
                Realism::default(),
            ),
            (
                "rectangle, slip and start error",
                paths::rectangle(),
                RobotParams::default(),
                slip,
            ),
            (
                "trapezoid, per-tick increments",
                paths::trapezoid(),
                per_tick,
                Realism::default(),
            ),
            (
                "rectangle, per-tick increments and slip",
                paths::rectangle(),
                per_tick,
                slip,
            ),
            (
                "CSV zigzag, 10 ticks a period, no delay",
                zigzag.clone(),
                slow_loop,
                Realism::default(),
            ),
            (
                "CSV zigzag, slip",
                zigzag,
                RobotParams::default(),
                Realism { seed: 3, ..slip },
            ),
            (
                "stall",
                stall.to_vec(),
                RobotParams::default(),
                Realism::default(),
            ),
        ];
        for (name, path, params, realism) in cases {
            let config = SimConfig {
                params,
                start: path_start(&path),
                realism,
                record_every: 1,
                ..SimConfig::default()
            };
            let events = simulate(&path, &config);
            let ticks = simulate(
                &path,
                &SimConfig {
                    tick_by_tick: true,
                    ..config
                },
            );
            // Debug prints every float in full and tells −0.0 from 0.0.
            assert_eq!(format!("{events:?}"), format!("{ticks:?}"), "{name}");
            assert_eq!(
                events.trajectory.len() as u64,
                events.metrics.samples,
                "{name}"
            );
            assert!(events.ticks > 5000, "{name}: {events:?}");
        }
    }

    #[test]
    fn scoring_only_the_objectives_scores_them_as_the_full_run_does() {
        for path in [paths::rectangle(), paths::trapezoid()] {
            let config = SimConfig {
                realism: Realism {
                    slip_left: 0.03,
                    seed: 2,
                    ..Realism::default()
                },
                ..SimConfig::default()
            };
            let full = simulate(&path, &config);
            let objectives = simulate(
                &path,
                &SimConfig {
                    objectives_only: true,
                    ..config
                },
            );
            let (a, b) = (full.metrics, objectives.metrics);
            assert_eq!(
                (
                    a.samples,
                    a.avg_cross_track_error_mm,
                    a.avg_velocity_error_mm_s
                ),
                (
                    b.samples,
                    b.avg_cross_track_error_mm,
                    b.avg_velocity_error_mm_s
                )
            );
            assert_eq!(a.max_cross_track_error_mm, b.max_cross_track_error_mm);
            assert_eq!(
                a.avg_measured_velocity_error_mm_s,
                b.avg_measured_velocity_error_mm_s
            );
            assert_eq!(
                (
                    full.reached_all_waypoints,
                    full.waypoints_reached,
                    full.ticks
                ),
                (
                    objectives.reached_all_waypoints,
                    objectives.waypoints_reached,
                    objectives.ticks
                )
            );
            assert_eq!(full.final_true_pose, objectives.final_true_pose);
            assert!(a.avg_path_distance_mm > 0.0 && full.path_length_mm > 1000.0);
            assert_eq!(
                (b.avg_path_distance_mm, objectives.path_length_mm),
                (0.0, 0.0)
            );
            assert_eq!(objectives.avg_measured_velocity_error_100ms_mm_s, 0.0);
        }
    }

    #[test]
    fn the_rectangle_scores_as_recorded() {
        // `robot-emulator sim --json --path rectangle` (and with `--slip-right 0.04
        // --slip-left 0.01 --start-error 5,-3,0.05 --seed 7`), printed by the tick-by-tick
        // simulator before the event-driven loop and the metrics' kept segments (which left
        // every bit as it was), and again when the heading's sine and cosine came to be
        // carried by rotation (`control::Odometry`), which moved the last digits (by 10⁻¹¹ mm
        // or less) and no step.
        let ideal = r#"{"avg_cross_track_error_mm":4.345025415834661,"avg_measured_velocity_error_100ms_mm_s":2.7006954594672306,"avg_measured_velocity_error_mm_s":8.945099752439202,"avg_path_distance_mm":2.8150215395065996,"avg_velocity_error_mm_s":2.6913868418998383,"duration_s":34.335,"final_pose":{"theta":-1.540592714587181,"x":199.257327994678,"y":226.7966408397279},"final_true_pose":{"theta":-1.540592714587181,"x":199.257327994678,"y":226.7966408397279},"max_cross_track_error_mm":26.97841175881112,"path_length_mm":1341.0796482896653,"reached_all_waypoints":true,"reference_length_mm":1400.0,"samples":6867,"stalled":null,"ticks":34335,"waypoints_reached":4}"#;
        let slipping = r#"{"avg_cross_track_error_mm":37.95951928564531,"avg_measured_velocity_error_100ms_mm_s":2.7006954594672306,"avg_measured_velocity_error_mm_s":8.945099752439202,"avg_path_distance_mm":39.87785094312202,"avg_velocity_error_mm_s":2.6913868418998383,"duration_s":34.335,"final_pose":{"theta":-1.540592714587181,"x":199.257327994678,"y":226.7966408397279},"final_true_pose":{"theta":-2.328370492364931,"x":153.53800702798225,"y":450.21973099468465},"max_cross_track_error_mm":152.51171859119512,"path_length_mm":1307.0198036095437,"reached_all_waypoints":true,"reference_length_mm":1400.0,"samples":6867,"stalled":null,"ticks":34335,"waypoints_reached":4}"#;
        let slip = slip_with_start_error();
        for (realism, recorded) in [(Realism::default(), ideal), (slip, slipping)] {
            let config = SimConfig {
                realism,
                ..SimConfig::default()
            };
            let result = simulate(&paths::rectangle(), &config);
            let json = serde_json::to_value(&result).unwrap().to_string();
            assert_eq!(json, recorded);
        }
    }
}
