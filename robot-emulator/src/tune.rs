//! Controller tuning as in the paper's Section 3: MOPSO over (k1, k2, k3, v_max, ω_max) in the
//! ranges of Table 2, each evaluation one simulated run of a path, minimising the average
//! cross-track error and the average linear velocity error.

use waylink_firmware::Point;
use waylink_firmware::params::RobotParams;

use crate::mopso::{Problem, Solution};
use crate::sim::{SimConfig, polyline_length, simulate};

/// Names of the tuned variables, in order.
pub const VARIABLES: [&str; 5] = ["k1", "k2", "k3", "v_max", "omega_max"];
/// Table 2's search ranges.
pub const RANGES: [(f64, f64); 5] = [
    (0.0, 5.0),
    (0.0, 5.0),
    (0.0, 5.0),
    (40.0, 100.0),
    (0.0, 0.75),
];

/// Objective values of a run that does not reach every waypoint: dominated by any run that does.
const PENALTY: f64 = 1.0e3;

/// The tuning problem for one path.
pub struct Tuning {
    path: Vec<Point>,
    base: SimConfig,
}

impl Tuning {
    /// Tunes on `path` (P_w0 first), the other parameters as in `base`. Runs are cut off at
    /// three times the path's length at v_r plus 30 s, and score only the objectives.
    pub fn new(path: Vec<Point>, mut base: SimConfig) -> Self {
        base.time_limit_s = 3.0 * polyline_length(&path) / base.params.v_r.max(1.0) + 30.0;
        base.record_every = 0;
        base.objectives_only = true;
        Self { path, base }
    }

    /// The parameters a candidate stands for.
    pub fn params(&self, x: &[f64]) -> RobotParams {
        RobotParams {
            k1: x[0],
            k2: x[1],
            k3: x[2],
            v_max: x[3],
            omega_max: x[4],
            ..self.base.params
        }
    }
}

impl Problem for Tuning {
    fn bounds(&self) -> &[(f64, f64)] {
        &RANGES
    }

    fn evaluate(&self, x: &[f64]) -> [f64; 2] {
        let config = SimConfig {
            params: self.params(x),
            ..self.base.clone()
        };
        let result = simulate(&self.path, &config);
        if result.reached_all_waypoints {
            [
                result.metrics.avg_cross_track_error_mm,
                result.metrics.avg_velocity_error_mm_s,
            ]
        } else {
            let missing = (self.path.len() - 1 - result.waypoints_reached) as f64;
            [PENALTY + 100.0 * missing, PENALTY]
        }
    }
}

/// The front without penalised (incomplete) runs.
pub fn feasible(front: Vec<Solution>) -> Vec<Solution> {
    front.into_iter().filter(|s| s.f[1] < PENALTY).collect()
}

/// A solution as the JSON body `PUT /api/robots/{name}/params` takes.
pub fn params_body(s: &Solution) -> serde_json::Value {
    let round = |v: f64| (v * 1e4).round() / 1e4;
    serde_json::json!({ "k1": round(s.x[0]), "k2": round(s.x[1]), "k3": round(s.x[2]), "v_max": round(s.x[3]), "omega_max": round(s.x[4]) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mopso::{Settings, optimise};
    use waylink_host::paths;

    #[test]
    fn the_papers_point_a_is_feasible_and_scored_like_the_simulator() {
        let tuning = Tuning::new(paths::trapezoid(), SimConfig::default());
        let f = tuning.evaluate(&[0.0247, 2.9671, 0.552, 41.0, 0.747]);
        let sim = simulate(&paths::trapezoid(), &SimConfig::default());
        assert_eq!(
            f,
            [
                sim.metrics.avg_cross_track_error_mm,
                sim.metrics.avg_velocity_error_mm_s
            ]
        );
        // No turning at all never reaches the second corner.
        assert!(tuning.evaluate(&[0.0, 0.0, 0.0, 41.0, 0.0])[0] >= PENALTY);
    }

    #[test]
    fn the_front_is_the_one_the_tick_by_tick_simulator_gave() {
        let settings = Settings {
            evaluations: 200,
            particles: 20,
            ..Settings::default()
        };
        let tuning = Tuning::new(paths::trapezoid(), SimConfig::default());
        let front = feasible(optimise(&tuning, &settings, &|_, _| {}).front());
        // `robot-emulator tune --json --evaluations 200 --particles 20`, printed before the
        // event-driven simulator and the objectives-only scoring, and again when the heading's
        // sine and cosine came to be carried by rotation (`control::Odometry`), which moved
        // the last digits (by about 10⁻¹¹) and nothing else.
        let recorded = [
            [5.311240298210456, 0.5868038899047477],
            [5.327185891743219, 0.5862370698266064],
            [5.329608553862319, 0.5833049091019394],
            [5.343787809375952, 0.5815435830111775],
            [5.361650451754105, 0.5807612664874864],
            [5.366862321915688, 0.5803695504336416],
        ];
        assert_eq!(front.iter().map(|s| s.f).collect::<Vec<_>>(), recorded);
        // The tick-by-tick loop with every metric kept finds the same front, variables and all.
        let mut reference = Tuning::new(paths::trapezoid(), SimConfig::default());
        reference.base.tick_by_tick = true;
        reference.base.objectives_only = false;
        assert_eq!(
            feasible(optimise(&reference, &settings, &|_, _| {}).front()),
            front
        );
    }

    #[test]
    fn a_short_tuning_run_finds_a_front_of_feasible_gains() {
        let tuning = Tuning::new(paths::trapezoid(), SimConfig::default());
        let settings = Settings {
            evaluations: 500,
            particles: 20,
            ..Settings::default()
        };
        let front = feasible(optimise(&tuning, &settings, &|_, _| {}).front());
        assert!(front.len() >= 3, "{front:?}");
        for s in &front {
            for (value, (lo, hi)) in s.x.iter().zip(RANGES) {
                assert!((lo..=hi).contains(value));
            }
            assert!(s.f[0] < 20.0 && s.f[1] < 20.0, "{s:?}");
        }
        assert!(params_body(&front[0])["omega_max"].is_number());
    }
}
