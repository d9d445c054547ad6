//! The run lifecycle: when a run starts and how it ends (from the robot's events and
//! telemetry), its live scoring with [`RunScorer`], and its recording, as effects.

use std::sync::Arc;

use waylink_protocol::{MissionState, RunMetrics, Telemetry};

use super::effect::{Decisions, Persist, RecordEntry};
use super::status::{PoseView, SessionEvent};
use crate::ids::{MissionId, RunId};
use crate::mission::StoredMission;
use crate::runs::{RunOutcome, RunScorer};

/// What a telemetry sample means for the run.
#[derive(Debug, Clone, PartialEq)]
pub enum Transition {
    /// Nothing changes.
    None,
    /// The robot drives this mission and no run is scored: start one.
    Start(MissionId),
    /// The run ended this way.
    End(RunOutcome, Option<String>),
}

/// A session's run, if one is in progress.
#[derive(Debug, Default)]
pub struct RunLifecycle {
    run: Option<RunScorer>,
}

impl RunLifecycle {
    /// The run in progress.
    pub fn active(&self) -> Option<&RunScorer> {
        self.run.as_ref()
    }

    /// True if a run of mission `id` is in progress.
    pub fn is_running(&self, id: MissionId) -> bool {
        self.run.as_ref().is_some_and(|r| r.mission_id() == id)
    }

    /// Starts run `id` of `mission` at reference velocity `v_r`, opening its recording;
    /// `hello` is the robot's hello frame, so a replay of the recording starts with it.
    pub fn begin(
        &mut self,
        out: &mut Decisions,
        id: RunId,
        mission: Arc<StoredMission>,
        v_r: f64,
        hello: Option<Vec<u8>>,
    ) {
        let run = RunScorer::new(
            id.clone(),
            out.robot(),
            mission.mission_id,
            mission.waypoints.clone(),
            v_r,
            out.unix_ms(),
        );
        tracing::info!(robot = %out.robot(), run = %id, mission = %mission.mission_id, "run started");
        let open = Persist::OpenRecording {
            run: id.clone(),
            robot: out.robot().to_string(),
            mission,
            hello,
            at_ns: out.unix_ns(),
        };
        out.persist(open);
        out.set_recording(Some(id));
        self.run = Some(run);
    }

    /// Ends the run in progress (if any) with `outcome`: stores its report, closes its
    /// recording and tells viewers.
    pub fn end(
        &mut self,
        out: &mut Decisions,
        outcome: RunOutcome,
        reason: Option<String>,
        robot_metrics: Option<RunMetrics>,
    ) {
        let Some(run) = self.run.take() else { return };
        let report = run.finish(outcome, reason, robot_metrics, out.unix_ms());
        tracing::info!(robot = %out.robot(), run = %report.id, ?outcome, cte = report.metrics.avg_cross_track_error_mm, "run ended");
        out.set_recording(None);
        let report = Box::new(report);
        let at_ns = out.unix_ns();
        out.persist(Persist::FinishRun {
            report: report.clone(),
            at_ns,
        });
        out.emit(SessionEvent::Run { report });
    }

    /// What telemetry in state `state` of mission `mission_id` means for the run.
    pub fn transition(&self, state: MissionState, mission_id: MissionId) -> Transition {
        match state {
            MissionState::Running if self.run.is_none() => Transition::Start(mission_id),
            MissionState::Completed => Transition::End(RunOutcome::Completed, None),
            MissionState::Aborted => Transition::End(RunOutcome::Aborted, Some("stopped".into())),
            MissionState::Failsafe => Transition::End(
                RunOutcome::Failsafe,
                Some("the robot's failsafe stopped it: the ground station was silent for longer than its timeout".into()),
            ),
            MissionState::Stalled => Transition::End(
                RunOutcome::Stalled,
                Some("the robot stopped: it made no progress toward its target".into()),
            ),
            MissionState::Empty | MissionState::Ready => Transition::End(
                RunOutcome::Interrupted,
                Some("the robot no longer runs the mission".into()),
            ),
            _ => Transition::None,
        }
    }

    /// Scores a sample of the run in progress and records it; no-op for other missions.
    pub fn on_telemetry(&mut self, out: &mut Decisions, t: &Telemetry) {
        let Some(run) = self
            .run
            .as_mut()
            .filter(|r| r.mission_id().get() == t.mission_id && t.state == MissionState::Running)
        else {
            return;
        };
        // The recording holds the samples the run was scored on, one pose each.
        if !run.on_telemetry(t) {
            return;
        }
        let cte = run.cross_track(
            f64::from(t.pose.x),
            f64::from(t.pose.y),
            usize::from(t.target_index),
        );
        out.record(RecordEntry::Pose(Box::new(PoseView::from_telemetry(
            t, cte,
        ))));
    }

    /// Records that target `index` was reached.
    pub fn on_waypoint_reached(&mut self, index: usize) {
        if let Some(run) = self.run.as_mut() {
            run.on_waypoint_reached(index);
        }
    }

    /// Records a link loss during the run.
    pub fn on_link_lost(&mut self) {
        if let Some(run) = self.run.as_mut() {
            run.on_link_lost();
        }
    }
}
