//! Upload bookkeeping: the [`MissionUploader`] of a session and the view of its latest upload,
//! with the events and store records each change of that view produces.

use std::sync::Arc;

use waylink_protocol::{Millis, MissionUploader, UploadConfig, UploadStatus};

use super::effect::{Decisions, Persist, UploadRecord};
use super::status::{SessionEvent, UploadState, UploadView};
use crate::ids::MissionId;
use crate::mission::StoredMission;

/// The uploads of one session.
pub struct Uploads {
    uploader: MissionUploader,
    view: Option<UploadView>,
}

impl Uploads {
    /// No upload yet.
    pub fn new(config: UploadConfig) -> Self {
        Self {
            uploader: MissionUploader::new(config),
            view: None,
        }
    }

    /// The uploader, for the messages and timers it shares with the rest of the session.
    pub fn uploader(&mut self) -> &mut MissionUploader {
        &mut self.uploader
    }

    /// True while chunks are being sent.
    pub fn in_progress(&self) -> bool {
        matches!(self.uploader.status(), UploadStatus::Uploading { .. })
    }

    /// When the uploader's next retransmission is due.
    pub fn poll_timeout(&self) -> Option<Millis> {
        self.uploader.poll_timeout()
    }

    /// Messages resent so far.
    pub fn retransmissions(&self) -> u64 {
        self.uploader.retransmissions()
    }

    /// Smoothed round trip of uploads, ms.
    pub fn srtt_ms(&self) -> Option<f32> {
        self.uploader.srtt_ms()
    }

    /// The latest upload.
    pub fn view(&self) -> Option<&UploadView> {
        self.view.as_ref()
    }

    /// Starts uploading `mission` at `now` to a robot that holds `capacity` waypoints.
    pub fn start(&mut self, now: Millis, mission: &StoredMission, capacity: u16) {
        self.uploader
            .start(now, mission.mission_id.get(), mission.wire(), capacity);
    }

    /// Cancels an upload in progress, failing it with `reason`; the failure notice if one was.
    pub fn cancel(&mut self, out: &mut Decisions, reason: &str) -> Option<String> {
        if !self.in_progress() {
            return None;
        }
        self.uploader.cancel();
        self.update(out, Some(reason.to_string()))
    }

    /// Brings the view up to date with the uploader; emits the change and records a finished
    /// upload. `error_override` replaces the uploader's reason for a failure. Returns the notice
    /// for the mission state if the upload has just failed.
    pub fn update(
        &mut self,
        out: &mut Decisions,
        error_override: Option<String>,
    ) -> Option<String> {
        let view = match self.uploader.status() {
            UploadStatus::Idle => return None,
            UploadStatus::Uploading {
                mission_id,
                acked,
                total,
            } => UploadView {
                mission_id: MissionId::new(mission_id),
                state: UploadState::Uploading,
                acked,
                total,
                elapsed_ms: None,
                error: None,
            },
            UploadStatus::Completed {
                mission_id,
                elapsed_ms,
            } => {
                let total = self.uploader.points().len();
                UploadView {
                    mission_id: MissionId::new(mission_id),
                    state: UploadState::Completed,
                    acked: total,
                    total,
                    elapsed_ms: Some(elapsed_ms),
                    error: None,
                }
            }
            UploadStatus::Failed { mission_id, error } => UploadView {
                mission_id: MissionId::new(mission_id),
                state: UploadState::Failed,
                acked: self.view.as_ref().map_or(0, |u| u.acked),
                total: self.uploader.points().len(),
                elapsed_ms: None,
                error: Some(error_override.unwrap_or_else(|| error.to_string())),
            },
        };
        if self.view.as_ref() == Some(&view) {
            return None;
        }
        let robot = out.robot().to_string();
        let notice = match view.state {
            UploadState::Uploading => None,
            UploadState::Completed => {
                tracing::info!(%robot, mission = %view.mission_id, elapsed_ms = view.elapsed_ms, "upload completed");
                None
            }
            UploadState::Failed => {
                let error = view.error.as_deref().unwrap_or("");
                tracing::warn!(%robot, mission = %view.mission_id, error, "upload failed");
                Some(format!("upload failed: {error}"))
            }
        };
        if view.state != UploadState::Uploading {
            let record = UploadRecord {
                robot,
                mission_id: view.mission_id,
                outcome: view.state,
                error: view.error.clone(),
                elapsed_ms: view.elapsed_ms,
            };
            let at_ms = out.unix_ms();
            out.persist(Persist::Upload { record, at_ms });
        }
        self.view = Some(view.clone());
        out.emit(SessionEvent::Upload(view));
        notice
    }
}

/// Keeps `mission` for the store (the shell writes it; the session needs it to score a run
/// after a restart).
pub fn persist_mission(out: &mut Decisions, mission: Arc<StoredMission>) {
    let at_ms = out.unix_ms();
    out.persist(Persist::Mission { mission, at_ms });
}
