//! What a session core decides beyond the bytes it sends: [`Effect`]s for the shell to carry
//! out (store writes, recording, look-ups) and events for viewers, collected in [`Decisions`].
//!
//! The core never waits for an effect. Store writes go to the store's writer in the order the
//! core decided them (recording samples may be dropped when the writer is behind, nothing
//! else); a look-up comes back through
//! [`SessionCore::on_mission_loaded`](super::core::SessionCore::on_mission_loaded) or
//! [`SessionCore::on_mission_lookup_failed`](super::core::SessionCore::on_mission_lookup_failed).

use std::sync::Arc;

use waylink_protocol::Millis;

use super::status::{LinkState, LinkStats, PoseView, SessionEvent, UploadState};
use crate::ids::{MissionId, RunId};
use crate::mission::StoredMission;
use crate::runs::RunReport;

/// An upload outcome, as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct UploadRecord {
    /// Robot name.
    pub robot: String,
    /// Mission id.
    pub mission_id: MissionId,
    /// `completed` or `failed`.
    pub outcome: UploadState,
    /// Why it failed.
    pub error: Option<String>,
    /// Time taken, ms.
    pub elapsed_ms: Option<u64>,
}

/// One entry of a run's recording.
#[derive(Debug, Clone)]
pub enum RecordEntry {
    /// Bytes received from the robot.
    Rx(Vec<u8>),
    /// A frame sent to the robot.
    Tx(Vec<u8>),
    /// A pose sample with its metrics.
    Pose(Box<PoseView>),
    /// A session event.
    Event(Arc<SessionEvent>),
    /// Link statistics.
    LinkStats(Box<LinkStats>),
}

/// A write for the store's writer, in the order the session produced it.
#[derive(Debug, Clone)]
pub enum Persist {
    /// Keep an uploaded mission (needed to score a run after a restart).
    Mission {
        /// The mission.
        mission: Arc<StoredMission>,
        /// Wall clock, Unix ms.
        at_ms: u64,
    },
    /// Record an upload's outcome.
    Upload {
        /// The outcome.
        record: UploadRecord,
        /// Wall clock, Unix ms.
        at_ms: u64,
    },
    /// Record a link state change.
    LinkEvent {
        /// Robot name.
        robot: String,
        /// New state.
        state: LinkState,
        /// Why.
        reason: Option<String>,
        /// Wall clock, Unix ms.
        at_ms: u64,
    },
    /// Open the recording of a run that has started.
    OpenRecording {
        /// The run.
        run: RunId,
        /// Robot name.
        robot: String,
        /// The mission it drives.
        mission: Arc<StoredMission>,
        /// The robot's hello as a wire frame, so a replay starts with a handshake.
        hello: Option<Vec<u8>>,
        /// Wall clock, Unix ns.
        at_ns: u64,
    },
    /// Append to the recording of a run (dropped, and counted, when the writer is behind).
    Record {
        /// The run.
        run: RunId,
        /// Wall clock, Unix ns.
        at_ns: u64,
        /// What to record.
        entry: RecordEntry,
    },
    /// Finish the run's recording (if any) and store its report.
    FinishRun {
        /// The report; its `recording` is filled in by the writer.
        report: Box<RunReport>,
        /// Wall clock, Unix ns.
        at_ns: u64,
    },
}

impl Persist {
    /// True if the write may be dropped when the writer falls behind: recording samples.
    pub fn is_droppable(&self) -> bool {
        matches!(self, Persist::Record { .. })
    }
}

/// What the shell must do for the core.
#[derive(Debug, Clone)]
pub enum Effect {
    /// A store write.
    Persist(Persist),
    /// Look mission `id` up in the store and hand it to the core.
    LoadMission(MissionId),
}

/// What a core has decided and the shell has not taken yet: effects and events, with the
/// clock they are stamped with.
#[derive(Debug)]
pub struct Decisions {
    robot: String,
    epoch_unix_ms: u64,
    now: Millis,
    recording: Option<RunId>,
    effects: Vec<Effect>,
    events: Vec<Arc<SessionEvent>>,
}

impl Decisions {
    /// Decisions of robot `robot`'s session; `epoch_unix_ms` is the wall clock at time 0.
    pub fn new(robot: &str, epoch_unix_ms: u64) -> Self {
        Self {
            robot: robot.to_string(),
            epoch_unix_ms,
            now: 0,
            recording: None,
            effects: Vec::new(),
            events: Vec::new(),
        }
    }

    /// The robot's name.
    pub fn robot(&self) -> &str {
        &self.robot
    }

    /// Sets the session time of what follows.
    pub fn set_now(&mut self, now: Millis) {
        self.now = now;
    }

    /// The session time of what follows.
    pub fn now(&self) -> Millis {
        self.now
    }

    /// Wall clock now, Unix ms.
    pub fn unix_ms(&self) -> u64 {
        self.epoch_unix_ms + self.now
    }

    /// Wall clock now, Unix ns.
    pub fn unix_ns(&self) -> u64 {
        self.unix_ms() * 1_000_000
    }

    /// Starts recording entries into run `run`'s recording (or stops, with `None`).
    pub fn set_recording(&mut self, run: Option<RunId>) {
        self.recording = run;
    }

    /// True while a run is recorded.
    pub fn recording(&self) -> bool {
        self.recording.is_some()
    }

    /// Adds an effect.
    pub fn effect(&mut self, effect: Effect) {
        self.effects.push(effect);
    }

    /// Adds a store write.
    pub fn persist(&mut self, write: Persist) {
        self.effects.push(Effect::Persist(write));
    }

    /// Records `entry` in the current run's recording, if a run is recorded.
    pub fn record(&mut self, entry: RecordEntry) {
        if let Some(run) = &self.recording {
            let write = Persist::Record {
                run: run.clone(),
                at_ns: self.unix_ns(),
                entry,
            };
            self.effects.push(Effect::Persist(write));
        }
    }

    /// Publishes `event` to viewers and records it in the run's recording.
    pub fn emit(&mut self, event: SessionEvent) {
        let event = Arc::new(event);
        self.record(RecordEntry::Event(event.clone()));
        self.events.push(event);
    }

    /// Effects since the last call.
    pub fn take_effects(&mut self) -> Vec<Effect> {
        std::mem::take(&mut self.effects)
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<Arc<SessionEvent>> {
        std::mem::take(&mut self.events)
    }
}
