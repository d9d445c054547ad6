//! Runs: from a start to completed, aborted, failsafe or interrupted, scored live from
//! telemetry with the paper's metrics (the same [`TrackingMetrics`] the simulator uses).

use serde::{Deserialize, Serialize};
use waylink_firmware::Point;
use waylink_firmware::metrics::{MetricsSummary, TrackingMetrics, cross_track_error};
use waylink_protocol::{RunMetrics, Telemetry};

use crate::ids::{MissionId, RunId};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunOutcome {
    /// The robot reached its last waypoint.
    Completed,
    /// Stopped by a command.
    Aborted,
    /// Stopped by the robot's failsafe: the ground went silent.
    Failsafe,
    /// The robot rebooted (or lost its mission) before the run ended.
    Interrupted,
    /// The robot made no progress toward its target for its stall timeout and stopped.
    Stalled,
}

impl RunOutcome {
    /// The outcome's name, as the API and the store spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Aborted => "aborted",
            Self::Failsafe => "failsafe",
            Self::Interrupted => "interrupted",
            Self::Stalled => "stalled",
        }
    }
}

/// A finished run: `GET /api/runs/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// Run id.
    pub id: RunId,
    /// Robot name.
    pub robot: String,
    /// Mission id.
    pub mission_id: MissionId,
    /// Waypoints in the mission (the start included).
    pub waypoints: usize,
    /// Outcome.
    pub outcome: RunOutcome,
    /// What happened, in words, where there is more to say than the outcome.
    pub reason: Option<String>,
    /// Wall-clock start, ms since the Unix epoch.
    pub started_at_ms: u64,
    /// Wall-clock end, ms since the Unix epoch.
    pub ended_at_ms: u64,
    /// Robot time from the first to the last sample, s.
    pub duration_s: f64,
    /// Targets reached (the start not counted).
    pub waypoints_reached: usize,
    /// True if every waypoint was reached.
    pub reached_all_waypoints: bool,
    /// The paper's metrics, scored by the ground station over the telemetry samples.
    pub metrics: MetricsSummary,
    /// The metrics as the robot computed them over every control period, when the event
    /// that ended the run carried them (not for a run interrupted by a lost link or a reboot).
    #[serde(default)]
    pub robot_metrics: Option<RunMetrics>,
    /// Telemetry samples left out of the metrics and the track because a value was not a
    /// finite number.
    #[serde(default)]
    pub non_finite_samples: u64,
    /// Times the link was lost during the run.
    pub link_losses: u64,
    /// The mission's waypoints, mm.
    pub mission: Vec<Point>,
    /// The driven track, one point per 100 ms of robot time or per sample if sparser, mm.
    pub track: Vec<[f32; 2]>,
    /// File name of the run's MCAP recording, if it was recorded.
    #[serde(default)]
    pub recording: Option<String>,
    /// What the recording's limits dropped (decimated or truncated), if anything.
    #[serde(default)]
    pub recording_limited: Option<String>,
}

/// A run summary for lists: the report without the mission and track.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary<'a> {
    /// Run id.
    pub id: &'a RunId,
    /// Robot name.
    pub robot: &'a str,
    /// Mission id.
    pub mission_id: MissionId,
    /// Waypoints.
    pub waypoints: usize,
    /// Outcome.
    pub outcome: RunOutcome,
    /// Reason.
    pub reason: Option<&'a str>,
    /// Start, Unix ms.
    pub started_at_ms: u64,
    /// End, Unix ms.
    pub ended_at_ms: u64,
    /// Duration, s.
    pub duration_s: f64,
    /// Targets reached.
    pub waypoints_reached: usize,
    /// Metrics.
    pub metrics: &'a MetricsSummary,
    /// The robot's own metrics, if it sent them.
    pub robot_metrics: Option<&'a RunMetrics>,
}

impl RunReport {
    /// The list form.
    pub fn summary(&self) -> RunSummary<'_> {
        RunSummary {
            id: &self.id,
            robot: &self.robot,
            mission_id: self.mission_id,
            waypoints: self.waypoints,
            outcome: self.outcome,
            reason: self.reason.as_deref(),
            started_at_ms: self.started_at_ms,
            ended_at_ms: self.ended_at_ms,
            duration_s: self.duration_s,
            waypoints_reached: self.waypoints_reached,
            metrics: &self.metrics,
            robot_metrics: self.robot_metrics.as_ref(),
        }
    }
}

/// Track points kept at most, so a long run stays a bounded report.
pub const MAX_TRACK_POINTS: usize = 20_000;

/// Scores a run in progress.
#[derive(Debug, Clone)]
pub struct RunScorer {
    id: RunId,
    robot: String,
    mission_id: MissionId,
    path: Vec<Point>,
    v_r: f64,
    metrics: TrackingMetrics,
    first_t_ms: Option<u32>,
    last_t_ms: u32,
    reached: usize,
    track: Vec<[f32; 2]>,
    last_track_t_ms: Option<u32>,
    started_at_ms: u64,
    link_losses: u64,
    non_finite_samples: u64,
}

/// True if every number of the sample the scorer uses is finite.
fn finite(t: &Telemetry) -> bool {
    [t.pose.x, t.pose.y, t.pose.theta, t.v_cmd, t.v_meas]
        .iter()
        .all(|v| v.is_finite())
}

impl RunScorer {
    /// Run `id` of mission `mission_id` along `path`, at reference velocity `v_r`, started
    /// at `started_at_ms` (Unix ms).
    pub fn new(
        id: RunId,
        robot: &str,
        mission_id: MissionId,
        path: Vec<Point>,
        v_r: f64,
        started_at_ms: u64,
    ) -> Self {
        Self {
            id,
            robot: robot.to_string(),
            mission_id,
            path,
            v_r,
            metrics: TrackingMetrics::new(),
            first_t_ms: None,
            last_t_ms: 0,
            reached: 0,
            track: Vec::new(),
            last_track_t_ms: None,
            started_at_ms,
            link_losses: 0,
            non_finite_samples: 0,
        }
    }

    /// Run id.
    pub fn id(&self) -> &RunId {
        &self.id
    }

    /// Mission id.
    pub fn mission_id(&self) -> MissionId {
        self.mission_id
    }

    /// Cross-track error of a position heading for `target`, mm, if the target is on the path.
    pub fn cross_track(&self, x: f64, y: f64, target: usize) -> Option<f64> {
        let to = *self.path.get(target)?;
        let from = self.path[target.saturating_sub(1)];
        Some(cross_track_error(Point { x, y }, from, to))
    }

    /// Adds a telemetry sample taken while the robot drives this run and says whether it was
    /// scored: a sample no later than the last one is left out, one with a non-finite value
    /// is counted and left out, and so is one with a target past the path's end (the robot's
    /// last frame of a completed mission, sent with the pose it stopped at).
    pub fn on_telemetry(&mut self, t: &Telemetry) -> bool {
        if self.first_t_ms.is_some_and(|_| t.time_ms <= self.last_t_ms) {
            return false;
        }
        if !finite(t) {
            self.non_finite_samples += 1;
            return false;
        }
        let position = Point {
            x: f64::from(t.pose.x),
            y: f64::from(t.pose.y),
        };
        let target = usize::from(t.target_index);
        if !self.metrics.add(
            position,
            self.path.as_slice(),
            target,
            f64::from(t.v_cmd),
            Some(f64::from(t.v_meas)),
            self.v_r,
        ) {
            return false;
        }
        self.first_t_ms.get_or_insert(t.time_ms);
        self.last_t_ms = t.time_ms;
        self.reached = self.reached.max(target.saturating_sub(1));
        if self.track.len() < MAX_TRACK_POINTS
            && self
                .last_track_t_ms
                .is_none_or(|last| t.time_ms >= last + 100)
        {
            self.track.push([t.pose.x, t.pose.y]);
            self.last_track_t_ms = Some(t.time_ms);
        }
        true
    }

    /// Records that target `index` was reached.
    pub fn on_waypoint_reached(&mut self, index: usize) {
        self.reached = self.reached.max(index);
    }

    /// Records a link loss during the run.
    pub fn on_link_lost(&mut self) {
        self.link_losses += 1;
    }

    /// Ends the run.
    pub fn finish(
        mut self,
        outcome: RunOutcome,
        reason: Option<String>,
        robot_metrics: Option<RunMetrics>,
        ended_at_ms: u64,
    ) -> RunReport {
        let targets = self.path.len().saturating_sub(1);
        if outcome == RunOutcome::Completed {
            self.reached = targets;
        }
        RunReport {
            id: self.id,
            robot: self.robot,
            mission_id: self.mission_id,
            waypoints: self.path.len(),
            outcome,
            reason,
            started_at_ms: self.started_at_ms,
            ended_at_ms,
            duration_s: f64::from(
                self.last_t_ms
                    .saturating_sub(self.first_t_ms.unwrap_or(self.last_t_ms)),
            ) / 1000.0,
            waypoints_reached: self.reached.min(targets),
            reached_all_waypoints: self.reached >= targets,
            metrics: self.metrics.summary(),
            robot_metrics,
            non_finite_samples: self.non_finite_samples,
            link_losses: self.link_losses,
            mission: self.path,
            track: self.track,
            recording: None,
            recording_limited: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use waylink_protocol::{MissionState, Pose};

    fn sample(t: u32, x: f32, y: f32, target: u16, v: f32) -> Telemetry {
        Telemetry {
            time_ms: t,
            pose: Pose { x, y, theta: 0.0 },
            v_cmd: v,
            omega_cmd: 0.0,
            v_meas: v,
            omega_meas: 0.0,
            target_index: target,
            mission_id: 1,
            state: MissionState::Running,
            steps_right: 0,
            steps_left: 0,
        }
    }

    fn scorer(path: Vec<Point>) -> RunScorer {
        RunScorer::new(
            RunId::new(1000, 1),
            "emu",
            MissionId::new(1),
            path,
            40.0,
            1000,
        )
    }

    #[test]
    fn scores_samples_and_ignores_repeats() {
        let path = vec![
            Point { x: 0.0, y: 0.0 },
            Point { x: 100.0, y: 0.0 },
            Point { x: 100.0, y: 100.0 },
        ];
        let mut run = scorer(path);
        let scored = [
            sample(0, 10.0, 2.0, 1, 40.0),
            sample(0, 10.0, 2.0, 1, 40.0),
            sample(500, 30.0, -4.0, 1, 38.0),
            sample(1500, 98.0, 30.0, 2, 36.0),
        ]
        .map(|t| run.on_telemetry(&t));
        assert_eq!(scored, [true, false, true, true]);
        assert_eq!(run.cross_track(50.0, 3.0, 1), Some(3.0));
        let report = run.finish(RunOutcome::Aborted, Some("stopped".into()), None, 9000);
        assert_eq!(report.metrics.samples, 3);
        // 2 mm and 4 mm from the first leg, 2 mm from the second (x = 100).
        assert!((report.metrics.avg_cross_track_error_mm - 8.0 / 3.0).abs() < 1e-9);
        assert_eq!(report.metrics.max_cross_track_error_mm, 4.0);
        assert!((report.metrics.avg_velocity_error_mm_s - 2.0).abs() < 1e-6);
        assert_eq!(report.duration_s, 1.5);
        assert_eq!(report.waypoints_reached, 1);
        assert!(!report.reached_all_waypoints);
        assert_eq!(report.track.len(), 3);
    }

    #[test]
    fn non_finite_telemetry_is_skipped_so_the_report_reads_back() {
        let path = vec![Point { x: 0.0, y: 0.0 }, Point { x: 100.0, y: 0.0 }];
        let mut run = scorer(path);
        let scored = [
            sample(0, 10.0, 2.0, 1, 40.0),
            sample(100, f32::NAN, f32::INFINITY, 1, 40.0),
            sample(200, 20.0, 2.0, 1, f32::NAN),
            sample(300, 30.0, 2.0, 1, 40.0),
        ]
        .map(|t| run.on_telemetry(&t));
        assert_eq!(scored, [true, false, false, true]);
        let report = run.finish(RunOutcome::Completed, None, None, 9000);
        let json = serde_json::to_string(&report).unwrap();
        let back: RunReport = serde_json::from_str(&json).expect("the report reads back");
        assert_eq!(back, report);
        assert_eq!(report.metrics.samples, 2);
        assert_eq!(report.metrics.avg_cross_track_error_mm, 2.0);
        assert_eq!(report.track, vec![[10.0, 2.0], [30.0, 2.0]]);
        assert_eq!(report.non_finite_samples, 2);
    }
}
