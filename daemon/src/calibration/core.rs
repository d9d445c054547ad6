//! The UMBmark procedure as a state machine, sans IO: what a calibration holds (the setup,
//! the start pose, every run's believed and measured end point, the result), what it asks the
//! robot to do next, and how it takes what the robot and the operator report.
//!
//! ```text
//! new ──▶ awaiting_run ──begin_run/on_started──▶ driving ──run ended: completed──▶ awaiting_measurement
//!              ▲   ▲                               │                                   │ measure
//!              │   └──run ended otherwise (note)───┘                                   │
//!              └───────────────────── more runs to go ─────────────────────────────────┤
//!                                                               last run measured ─────▶ complete ──apply──▶ applied
//! ```
//!
//! Runs go clockwise first (runs 1 to n), then counter-clockwise (n + 1 to 2n). Before each run
//! the operator sets the robot back on the start mark, facing the start heading; the run's
//! mission is the square from that pose ([`umbmark::square`]).

use serde::{Deserialize, Serialize};
use waylink_firmware::path::MAX_COORDINATE_MM;
use waylink_firmware::{Point, Pose};
use waylink_host::umbmark::{self, Direction, Geometry, Run};

use super::square::{DoesNotFit, check_fits, direction_name};
use crate::fleet::state::RobotView;
use crate::ids::MissionId;
use crate::plan::{Arena, MAX_ARENA_MM, ROBOT_RADIUS_MM};
use crate::session::status::{LinkState, MissionStateView, UploadState};

/// The side of the test square by default, mm (UMBmark's 4 m scaled to an e-puck's arena).
pub const DEFAULT_SIDE_MM: f64 = 400.0;
/// The sides a square may have, mm.
pub const SIDE_RANGE_MM: std::ops::RangeInclusive<f64> = 100.0..=5000.0;
/// Runs each way by default, as the paper.
pub const DEFAULT_RUNS: usize = 5;
/// Runs each way at most.
pub const MAX_RUNS: usize = 20;
/// Measured speeds under which the robot stands still: mm/s and rad/s.
const STILL: (f64, f64) = (1.0, 0.01);

/// Why a calibration step is refused. Each sentence says what is wrong and what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A setup value outside its range.
    #[error("{0}")]
    Setup(String),
    /// The square does not fit in the arena.
    #[error(transparent)]
    DoesNotFit(#[from] Box<DoesNotFit>),
    /// The robot cannot take a calibration step now (not connected, moving, driving).
    #[error("{0}")]
    Robot(String),
    /// The step does not belong to the calibration's state (a measurement before the run
    /// ended, a run while one awaits its measurement, apply before the result).
    #[error("{0}")]
    State(String),
    /// A measured end point that cannot be right.
    #[error("{0}")]
    Measurement(String),
    /// The maths refused the runs.
    #[error(transparent)]
    Umbmark(#[from] umbmark::UmbmarkError),
}

/// What an operator asks for when a calibration begins.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// The arena the square must fit in (x in [0, width], y in [0, height], mm).
    pub arena: Arena,
    /// The square's side L, mm.
    #[serde(default = "default_side")]
    pub side_mm: f64,
    /// Runs each way (clockwise, then counter-clockwise).
    #[serde(default = "default_runs")]
    pub runs: usize,
}

fn default_side() -> f64 {
    DEFAULT_SIDE_MM
}

fn default_runs() -> usize {
    DEFAULT_RUNS
}

/// Whether the robot may begin a calibration step now, and from where: connected and
/// introduced, pose known, no mission driving, paused or uploading, standing still.
fn ready(now: &RobotView) -> Result<Pose, CalibrationError> {
    let refuse = |why: String| Err(CalibrationError::Robot(why));
    if now.link != LinkState::Connected || now.capacity.is_none() {
        return refuse(format!(
            "the robot is not connected ({})",
            now.link_reason.as_deref().unwrap_or(now.link.as_str())
        ));
    }
    let Some((x, y, theta)) = now.pose else {
        return refuse("the robot has not reported its pose yet".into());
    };
    if let state @ (MissionStateView::Running | MissionStateView::Paused) = now.mission_state {
        let state = serde_json::to_value(state).unwrap_or_default();
        return refuse(format!(
            "the robot's mission is {}: stop it first",
            state.as_str().unwrap_or("running")
        ));
    }
    if let Some((_, UploadState::Uploading, _)) = now.upload {
        return refuse("an upload to the robot is under way; wait for it to end".into());
    }
    let (v, omega) = now.velocity;
    if v.abs() > STILL.0 || omega.abs() > STILL.1 {
        return refuse(format!(
            "the robot is not standing still ({v:.1} mm/s, {omega:.3} rad/s): wait until it stops"
        ));
    }
    Ok(Pose { x, y, theta })
}

/// One run that ended at the square's start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Which way it drove.
    pub direction: Direction,
    /// The mission it drove.
    pub mission_id: MissionId,
    /// Where the robot's dead reckoning put its end, in the arena's frame, mm.
    pub believed: Point,
    /// Where the operator measured its end, in the arena's frame, mm; `None` until entered.
    pub measured: Option<Point>,
}

/// Where a calibration stands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "step")]
pub enum Step {
    /// The next run may begin (the robot on the start mark).
    AwaitingRun,
    /// A run is being driven.
    Driving {
        /// The run's mission.
        mission_id: MissionId,
    },
    /// The last run ended; its end point is to be measured.
    AwaitingMeasurement,
    /// Every run is measured; the result is there.
    Complete,
    /// The corrected geometry is set on the robot.
    Applied {
        /// When the robot confirmed it, Unix ms.
        at_ms: u64,
    },
}

/// The last applied calibration of the robot when this one began: this one's figure is its
/// "after".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Previous {
    /// Its id.
    pub id: u64,
    /// Its E_max,syst, before its correction, mm.
    pub e_max_syst_mm: f64,
}

/// A calibration: setup, runs, result; stored as it is after every step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Its id in the store.
    pub id: u64,
    /// The robot.
    pub robot: String,
    /// When it began, Unix ms.
    pub created_at_ms: u64,
    /// The arena.
    pub arena: Arena,
    /// The square's side L, mm.
    pub side_mm: f64,
    /// Runs each way.
    pub runs_per_direction: usize,
    /// The start mark: every run begins here, in the arena's frame (mm, rad).
    pub start: Pose,
    /// The geometry the robot ran with when the calibration began.
    pub geometry: Geometry,
    /// The runs that reached the end of the square, in order.
    pub runs: Vec<RunRecord>,
    /// Where it stands.
    pub step: Step,
    /// Why the last run must be driven again, if it did not complete.
    pub note: Option<String>,
    /// The result, once every run is measured.
    pub result: Option<umbmark::Calibration>,
    /// The robot's last applied calibration when this began, whose correction this one's
    /// figure measures.
    pub previous: Option<Previous>,
}

/// How a run's mission ended, as the robot's status shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    /// It reached the square's last corner, the start; the robot believes it stands here.
    Completed(Pose),
    /// It ended otherwise (aborted, stalled, interrupted, replaced), and why.
    Failed(String),
}

/// The next run: what to set and drive.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOrder {
    /// Its number, from 1.
    pub number: usize,
    /// Which way.
    pub direction: Direction,
    /// The pose to set on the robot, standing on the start mark.
    pub start: Pose,
    /// The square's waypoints from there.
    pub waypoints: Vec<Point>,
}

fn finite(value: f64) -> bool {
    value.is_finite()
}

impl Calibration {
    /// A new calibration of `robot` (id 0 until stored), starting where the robot stands.
    pub fn new(
        robot: &str,
        setup: Setup,
        now: &RobotView,
        geometry: Geometry,
        created_at_ms: u64,
        previous: Option<Previous>,
    ) -> Result<Self, CalibrationError> {
        let setup_error = |s: String| Err(CalibrationError::Setup(s));
        if !(finite(setup.side_mm) && SIDE_RANGE_MM.contains(&setup.side_mm)) {
            return setup_error(format!(
                "side_mm is {}, it must be within {} to {} mm",
                setup.side_mm,
                SIDE_RANGE_MM.start(),
                SIDE_RANGE_MM.end()
            ));
        }
        let runs = umbmark::MIN_RUNS_PER_DIRECTION..=MAX_RUNS;
        if !runs.contains(&setup.runs) {
            return setup_error(format!(
                "runs is {}: UMBmark needs {} to {} runs each way (the paper drives 5)",
                setup.runs,
                runs.start(),
                runs.end()
            ));
        }
        let a = setup.arena;
        let side = |v: f64| finite(v) && v > 0.0 && v <= MAX_ARENA_MM;
        if !(side(a.width) && side(a.height)) {
            return setup_error(format!(
                "the arena must have a positive width and height of at most {MAX_ARENA_MM} mm, got {} × {}",
                a.width, a.height
            ));
        }
        let start = ready(now)?;
        check_fits(start, setup.side_mm, a, ROBOT_RADIUS_MM).map_err(Box::new)?;
        Ok(Self {
            id: 0,
            robot: robot.to_string(),
            created_at_ms,
            arena: a,
            side_mm: setup.side_mm,
            runs_per_direction: setup.runs,
            start,
            geometry,
            runs: Vec::new(),
            step: Step::AwaitingRun,
            note: None,
            result: None,
            previous,
        })
    }

    /// Runs in all, both ways.
    pub fn total_runs(&self) -> usize {
        2 * self.runs_per_direction
    }

    /// The direction of run `index` (from 0).
    pub fn direction_of(&self, index: usize) -> Direction {
        if index < self.runs_per_direction {
            Direction::Cw
        } else {
            Direction::Ccw
        }
    }

    fn step_name(&self) -> &'static str {
        match self.step {
            Step::AwaitingRun => "awaiting a run",
            Step::Driving { .. } => "driving a run",
            Step::AwaitingMeasurement => "awaiting the measurement of its last run",
            Step::Complete => "complete",
            Step::Applied { .. } => "applied",
        }
    }

    fn wrong_step(&self, wanted: &str) -> CalibrationError {
        CalibrationError::State(format!(
            "calibration {} is {}: {wanted}",
            self.id,
            self.step_name()
        ))
    }

    /// The next run, if one may begin now with the robot as it is.
    pub fn begin_run(&self, now: &RobotView) -> Result<RunOrder, CalibrationError> {
        if self.step != Step::AwaitingRun {
            let wanted = match self.step {
                Step::AwaitingMeasurement => {
                    "enter the measured end point of the last run before the next"
                }
                Step::Driving { .. } => "wait for the run under way to end",
                _ => "every run is done",
            };
            return Err(self.wrong_step(wanted));
        }
        ready(now)?;
        let index = self.runs.len();
        let direction = self.direction_of(index);
        Ok(RunOrder {
            number: index + 1,
            direction,
            start: self.start,
            waypoints: umbmark::square(self.start, self.side_mm, direction).to_vec(),
        })
    }

    /// The run's mission is uploaded and started.
    pub fn on_started(&mut self, mission_id: MissionId) {
        self.step = Step::Driving { mission_id };
        self.note = None;
    }

    /// How the run driving `mission_id` has ended, if it has, by `now`.
    pub fn run_end(mission_id: MissionId, now: &RobotView) -> Option<RunEnd> {
        let (held, state) = (now.mission_id, now.mission_state);
        let why = |what: &str| {
            let reason = now.mission_reason.as_deref().map(|r| format!(": {r}"));
            Some(RunEnd::Failed(format!(
                "{what}{}",
                reason.unwrap_or_default()
            )))
        };
        if held != Some(mission_id) {
            return why(
                "the robot no longer holds the run's mission (another was uploaded, or it rebooted)",
            );
        }
        match state {
            // The end pose is a telemetry sample taken after the run ended (the robot reports
            // no wheel speed then), not the last one while it drove, which the robot's event
            // may overtake.
            MissionStateView::Completed if now.velocity == (0.0, 0.0) => {
                let (x, y, theta) = now.pose?;
                Some(RunEnd::Completed(Pose { x, y, theta }))
            }
            MissionStateView::Completed => None,
            MissionStateView::Aborted => why("it was aborted"),
            MissionStateView::Stalled => why("it stalled"),
            MissionStateView::Interrupted => why("it was interrupted"),
            MissionStateView::Failed | MissionStateView::None => why("the mission was lost"),
            MissionStateView::Uploading
            | MissionStateView::Ready
            | MissionStateView::Running
            | MissionStateView::Paused => None,
        }
    }

    /// Takes how the run under way ended: a completed run awaits its measurement; any other
    /// end leaves the run to be driven again, with a note saying why.
    pub fn on_run_end(&mut self, end: RunEnd) {
        let Step::Driving { mission_id } = self.step else {
            return;
        };
        let index = self.runs.len();
        match end {
            RunEnd::Completed(pose) => {
                self.runs.push(RunRecord {
                    direction: self.direction_of(index),
                    mission_id,
                    believed: Point {
                        x: pose.x,
                        y: pose.y,
                    },
                    measured: None,
                });
                self.step = Step::AwaitingMeasurement;
            }
            RunEnd::Failed(why) => {
                self.note = Some(format!(
                    "run {} ({}) did not complete: {why}; set the robot on the start mark and drive it again",
                    index + 1,
                    direction_name(self.direction_of(index))
                ));
                self.step = Step::AwaitingRun;
            }
        }
    }

    /// The measured end point of the last run (arena frame, mm). Refused unless the run awaits
    /// it, or when it is not a finite coordinate within the waypoint limit, or lies farther from
    /// where the robot believed it stopped than UMBmark's model allows. After the last run the
    /// result is computed.
    pub fn measure(&mut self, point: Point) -> Result<(), CalibrationError> {
        if self.step != Step::AwaitingMeasurement {
            let wanted = match self.step {
                Step::AwaitingRun => {
                    "a measurement belongs to a run that completed; drive the next run first"
                }
                Step::Driving { .. } => {
                    "wait for the run under way to end, then measure where it stopped"
                }
                _ => "every run is measured already",
            };
            return Err(self.wrong_step(wanted));
        }
        if ![point.x, point.y]
            .iter()
            .all(|v| finite(*v) && v.abs() <= MAX_COORDINATE_MM)
        {
            return Err(CalibrationError::Measurement(format!(
                "the measured end point must be finite with |x|, |y| ≤ {MAX_COORDINATE_MM} mm, got ({}, {})",
                point.x, point.y
            )));
        }
        let index = self.runs.len() - 1;
        let record = self.runs[index];
        let error = point.x - record.believed.x;
        let error_y = point.y - record.believed.y;
        let off = error.hypot(error_y);
        let limit = umbmark::MAX_END_ERROR_FRACTION * self.side_mm;
        if off > limit {
            return Err(CalibrationError::Measurement(format!(
                "the measured end point ({:.1}, {:.1}) of run {} is {off:.1} mm from where the robot believes it stopped ({:.1}, {:.1}), more than {limit:.1} mm (a quarter of the side): that is far off the square; check the tape, the axes and the unit (mm, in the arena's frame)",
                point.x,
                point.y,
                index + 1,
                record.believed.x,
                record.believed.y
            )));
        }
        self.runs[index].measured = Some(point);
        if self.runs.len() < self.total_runs() {
            self.step = Step::AwaitingRun;
            return Ok(());
        }
        let runs: Vec<Run> = self
            .runs
            .iter()
            .map(|r| Run {
                direction: r.direction,
                measured: umbmark::to_run_frame(self.start, r.measured.unwrap_or(r.believed)),
                believed: umbmark::to_run_frame(self.start, r.believed),
            })
            .collect();
        let result = umbmark::evaluate(self.side_mm, &runs, self.geometry)?;
        self.result = Some(result);
        self.step = Step::Complete;
        Ok(())
    }

    /// The geometry to set on the robot: the result's correction.
    pub fn correction(&self) -> Result<Geometry, CalibrationError> {
        match (&self.step, &self.result) {
            (Step::Complete | Step::Applied { .. }, Some(result)) => Ok(result.corrected),
            _ => Err(self.wrong_step("apply needs the result of every run measured")),
        }
    }

    /// The robot confirmed the correction at `at_ms` (Unix ms).
    pub fn on_applied(&mut self, at_ms: u64) {
        self.step = Step::Applied { at_ms };
    }

    /// A calibration stored while driving whose run nobody watches any more (the daemon
    /// restarted): the run is to be driven again.
    pub fn on_unwatched(&mut self) {
        self.on_run_end(RunEnd::Failed(
            "the ground station restarted during the run".into(),
        ));
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn geometry() -> Geometry {
        Geometry {
            right_wheel_diameter_mm: 41.0,
            left_wheel_diameter_mm: 41.0,
            track_width_mm: 53.0,
        }
    }

    fn robot() -> RobotView {
        RobotView {
            link: LinkState::Connected,
            capacity: Some(1024),
            pose: Some((500.0, 800.0, 0.0)),
            ..RobotView::unknown()
        }
    }

    fn setup(runs: usize) -> Setup {
        Setup {
            arena: Arena {
                width: 1000.0,
                height: 1600.0,
            },
            side_mm: 400.0,
            runs,
        }
    }

    /// A calibration of `runs` each way from (500, 800) facing +x, in a 1000 × 1600 arena.
    pub(crate) fn calibration(runs: usize) -> Calibration {
        Calibration::new("emu", setup(runs), &robot(), geometry(), 1, None).unwrap()
    }

    /// Drives the next run to completion with the robot believing it stopped at `believed`.
    fn complete_run(c: &mut Calibration, mission: u32, believed: Point) {
        let order = c.begin_run(&robot()).unwrap();
        assert_eq!(order.waypoints[0], order.waypoints[4]);
        let id = MissionId::new(mission);
        c.on_started(id);
        let mut now = robot();
        (now.mission_id, now.mission_state) = (Some(id), MissionStateView::Running);
        assert_eq!(Calibration::run_end(id, &now), None);
        (now.mission_id, now.mission_state) = (Some(id), MissionStateView::Completed);
        now.pose = Some((believed.x, believed.y, 0.1));
        // The last telemetry while driving does not end the run: the one after it does.
        now.velocity = (40.0, 0.0);
        assert_eq!(Calibration::run_end(id, &now), None);
        now.velocity = (0.0, 0.0);
        let end = Calibration::run_end(id, &now).unwrap();
        c.on_run_end(end);
        assert_eq!(c.step, Step::AwaitingMeasurement);
    }

    #[test]
    fn runs_alternate_clockwise_then_counter_clockwise_and_the_result_comes_after_the_last() {
        let mut c = calibration(2);
        let mut directions = Vec::new();
        for n in 0..4 {
            directions.push(c.begin_run(&robot()).unwrap().direction);
            complete_run(&mut c, n + 1, Point { x: 500.0, y: 800.0 });
            assert_eq!(c.result, None);
            // Clockwise runs end to the right (−y of the start frame), counter-clockwise left:
            // a track width error.
            let y = if n < 2 { 795.0 } else { 805.0 };
            c.measure(Point { x: 498.0, y }).unwrap();
        }
        assert_eq!(
            directions,
            [Direction::Cw, Direction::Cw, Direction::Ccw, Direction::Ccw]
        );
        assert_eq!(c.step, Step::Complete);
        let result = c.result.unwrap();
        assert_eq!((result.cw.runs, result.ccw.runs), (2, 2));
        assert!(
            (result.e_max_syst_mm - 29f64.sqrt()).abs() < 1e-9,
            "{result:?}"
        );
        assert_eq!(c.correction().unwrap(), result.corrected);
        assert!(matches!(
            c.begin_run(&robot()),
            Err(CalibrationError::State(_))
        ));
    }

    #[test]
    fn the_measurement_is_taken_against_the_believed_end_in_the_start_frame() {
        let mut turned = robot();
        turned.pose = Some((500.0, 800.0, std::f64::consts::PI));
        let mut c = Calibration::new("emu", setup(2), &turned, geometry(), 1, None).unwrap();
        for n in 0..4 {
            complete_run(&mut c, n + 1, Point { x: 503.0, y: 800.0 });
            // 2 mm behind the believed end along +x of the arena: 2 mm ahead in the start
            // frame, which faces −x.
            c.measure(Point { x: 501.0, y: 800.0 }).unwrap();
        }
        let result = c.result.unwrap();
        assert!((result.cw.centroid.x - 2.0).abs() < 1e-9, "{result:?}");
        assert!(result.cw.centroid.y.abs() < 1e-9, "{result:?}");
    }

    #[test]
    fn a_run_that_did_not_complete_is_driven_again_with_a_note() {
        let mut c = calibration(2);
        c.begin_run(&robot()).unwrap();
        let id = MissionId::new(7);
        c.on_started(id);
        let mut now = robot();
        (now.mission_id, now.mission_state) = (Some(id), MissionStateView::Stalled);
        now.mission_reason = Some("stalled: no progress toward waypoint 2".into());
        c.on_run_end(Calibration::run_end(id, &now).unwrap());
        assert_eq!(c.step, Step::AwaitingRun);
        let note = c.note.clone().unwrap();
        assert!(
            note.starts_with("run 1 (cw) did not complete: it stalled: stalled: no progress"),
            "{note}"
        );
        assert!(c.runs.is_empty());
        // Another mission on the robot ends the run too.
        c.on_started(id);
        (now.mission_id, now.mission_state) = (Some(MissionId::new(8)), MissionStateView::Running);
        let end = Calibration::run_end(id, &now).unwrap();
        assert!(matches!(&end, RunEnd::Failed(why) if why.contains("no longer holds")));
        c.on_run_end(end);
        // And a restart of the daemon during a run.
        c.on_started(id);
        c.on_unwatched();
        assert!(
            c.note
                .as_deref()
                .unwrap()
                .contains("restarted during the run")
        );
        assert_eq!(c.begin_run(&robot()).unwrap().number, 1);
    }

    #[test]
    fn a_measurement_is_refused_before_its_run_and_far_off_the_square() {
        let mut c = calibration(2);
        let before = c.measure(Point { x: 500.0, y: 800.0 }).unwrap_err();
        assert!(
            before.to_string().contains("drive the next run first"),
            "{before}"
        );
        complete_run(&mut c, 1, Point { x: 500.0, y: 810.0 });
        let far = c.measure(Point { x: 500.0, y: 911.0 }).unwrap_err();
        assert!(
            far.to_string()
                .contains("is 101.0 mm from where the robot believes it stopped (500.0, 810.0), more than 100.0 mm"),
            "{far}"
        );
        let nan = c.measure(Point {
            x: f64::NAN,
            y: 800.0,
        });
        assert!(matches!(nan, Err(CalibrationError::Measurement(_))));
        // Nothing refused was kept; a good one is.
        assert_eq!(c.runs[0].measured, None);
        c.measure(Point { x: 500.0, y: 910.0 }).unwrap();
        assert_eq!(c.runs[0].measured, Some(Point { x: 500.0, y: 910.0 }));
        assert_eq!(c.step, Step::AwaitingRun);
        assert!(c.correction().is_err());
    }

    #[test]
    fn bad_setups_are_refused_with_their_limits() {
        let refused = |setup: Setup| {
            Calibration::new("emu", setup, &robot(), geometry(), 1, None)
                .unwrap_err()
                .to_string()
        };
        let few = refused(setup(1));
        assert!(
            few.contains("runs is 1: UMBmark needs 2 to 20 runs each way"),
            "{few}"
        );
        assert!(refused(setup(21)).contains("2 to 20"));
        let tiny = refused(Setup {
            side_mm: 50.0,
            ..setup(5)
        });
        assert!(tiny.contains("within 100 to 5000 mm"), "{tiny}");
        let big = refused(Setup {
            side_mm: 900.0,
            ..setup(5)
        });
        assert!(big.contains("leaves the 1000 × 1600 mm arena"), "{big}");
        let arena = refused(Setup {
            arena: Arena {
                width: f64::INFINITY,
                height: 10.0,
            },
            ..setup(5)
        });
        assert!(arena.contains("positive width and height"), "{arena}");
    }

    #[test]
    fn the_robot_must_be_connected_and_stand_still_with_no_mission_driving() {
        let mut moving = robot();
        moving.velocity = (12.0, 0.0);
        let error = Calibration::new("emu", setup(5), &moving, geometry(), 1, None).unwrap_err();
        assert!(
            error.to_string().contains("not standing still (12.0 mm/s"),
            "{error}"
        );
        let mut running = robot();
        (running.mission_id, running.mission_state) =
            (Some(MissionId::new(3)), MissionStateView::Running);
        let error = Calibration::new("emu", setup(5), &running, geometry(), 1, None).unwrap_err();
        assert!(
            error
                .to_string()
                .contains("mission is running: stop it first"),
            "{error}"
        );
        let mut gone = robot();
        (gone.link, gone.link_reason) = (LinkState::Lost, Some("link lost".into()));
        let c = calibration(5);
        assert_eq!(
            c.begin_run(&gone).unwrap_err().to_string(),
            "the robot is not connected (link lost)"
        );
        let mut blind = robot();
        blind.pose = None;
        assert!(c.begin_run(&blind).is_err());
    }
}
