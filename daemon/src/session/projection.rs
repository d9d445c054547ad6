//! The status projection: what a session shows the API, computed from the core's state.

use waylink_protocol::{MissionState, MissionSummary, Telemetry};

use super::core::SessionCore;
use super::status::{MissionStateView, MissionView, PoseView, RobotStatus};
use crate::ids::{Hex, MissionId};

/// The API's view of the robot's own mission state.
fn mission_state_view(state: Option<MissionState>) -> MissionStateView {
    match state {
        None | Some(MissionState::Empty) => MissionStateView::None,
        Some(MissionState::Ready) => MissionStateView::Ready,
        Some(MissionState::Running) => MissionStateView::Running,
        Some(MissionState::Paused) => MissionStateView::Paused,
        Some(MissionState::Completed) => MissionStateView::Completed,
        Some(MissionState::Stalled) => MissionStateView::Stalled,
        Some(_) => MissionStateView::Aborted,
    }
}

/// True if telemetry `t` reports the progress of a run of the held mission: the mission the
/// robot holds, running or paused. The latest telemetry can be older than the run (the robot
/// sends it at its own rate), and a target read off the previous mission's last telemetry is
/// no progress of the new one.
fn of_run(t: &Telemetry, held: Option<MissionSummary>) -> bool {
    held.is_some_and(|s| s.mission_id == t.mission_id)
        && matches!(t.state, MissionState::Running | MissionState::Paused)
}

impl SessionCore {
    /// The status snapshot.
    pub fn status(&self) -> RobotStatus {
        let counters = if self.transport_open {
            *self.decoder.counters()
        } else {
            Default::default()
        };
        let mut stats = self.stats.with_counters(&counters);
        stats.retransmissions = self.uploads.retransmissions() + self.commands.retransmissions();
        stats.rtt_ms = self.rtt_ms;
        stats.srtt_ms = self
            .commands
            .srtt_ms()
            .or(self.uploads.srtt_ms())
            .map(f64::from);
        let pose = self.telemetry.map(|t| {
            let cte = self.runs.active().and_then(|r| {
                r.cross_track(
                    f64::from(t.pose.x),
                    f64::from(t.pose.y),
                    usize::from(t.target_index),
                )
            });
            PoseView::from_telemetry(&t, cte).rounded()
        });
        let summary = self.summary;
        let (state, reason) = if self.uploads.in_progress() {
            (MissionStateView::Uploading, None)
        } else if let Some((state, reason)) = &self.notice {
            (*state, Some(reason.clone()))
        } else {
            (mission_state_view(summary.map(|s| s.state)), None)
        };
        let running = summary
            .is_some_and(|s| matches!(s.state, MissionState::Running | MissionState::Paused));
        let held = summary.filter(|s| s.mission_id != 0);
        RobotStatus {
            name: self.name.clone(),
            address: self.address.clone(),
            link: self.link,
            reason: self.reason.clone(),
            robot: self.robot,
            pose,
            mission: MissionView {
                state,
                reason,
                mission_id: held.map(|s| MissionId::new(s.mission_id)),
                count: summary.map_or(0, |s| s.count),
                crc: held.map(|s| Hex(s.crc)),
                target: self
                    .telemetry
                    .filter(|t| running && of_run(t, held))
                    .map(|t| t.target_index),
                upload: self.uploads.view().cloned(),
            },
            run_id: self.runs.active().map(|r| r.id().clone()),
            stop: self.pending_stop(),
            params: self.params,
            stats,
        }
    }
}
