//! The data directory: the run history database ([`db`]) and the runs' MCAP recordings,
//! behind one writer thread.
//!
//! ```text
//! sessions ──try_send(Persist)──▶ ┌──────────────── bounded queue ───────────────┐
//! API ──call(closure).await─────▶ │ writer thread: SQLite, recordings, in order  │
//!                                 └──────────────────────────────────────────────┘
//! ```
//!
//! Nothing else touches the disk's history: no SQLite call or recording write runs on the
//! async runtime, so a slow fsync delays no heartbeat and no HTTP answer that does not read
//! the history. Sessions never wait for the writer: a write that finds the queue full is kept
//! by the session ([`crate::session::outbox`]) or, for recording samples, dropped and counted.
//! Reads queue behind the writes sent before them, so an answer reflects every event a client
//! has already seen (a run's report is there once its `run` event was published).

pub mod db;

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{mpsc, oneshot, watch};

use crate::calibration::Calibration;
use crate::ids::{MissionId, RunId};
use crate::mission::StoredMission;
use crate::recording::{Recorder, RecordingError, RecordingLimits};
use crate::runs::RunReport;
use crate::session::effect::{Persist, RecordEntry, UploadRecord};
use db::{Database, StoredRun};

/// Why the store failed. The messages name no path: they reach API clients.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A file or directory could not be read or written.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// Cause.
        source: std::io::Error,
    },
    /// SQLite failed.
    #[error("the run history database failed: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// Stored data did not read back.
    #[error("the run history is damaged: {0}")]
    Corrupt(String),
    /// A recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The writer did not answer in time (the disk is stalled).
    #[error("the run history did not answer within {} s (the disk is busy)", STORE_TIMEOUT.as_secs())]
    Busy,
    /// The writer has stopped (the daemon is shutting down).
    #[error("the run history is closed")]
    Closed,
}

impl StoreError {
    /// True if the disk (or the database) is full.
    pub fn is_disk_full(&self) -> bool {
        match self {
            StoreError::Sqlite(rusqlite::Error::SqliteFailure(e, _)) => {
                e.code == rusqlite::ErrorCode::DiskFull
            }
            StoreError::Io { source, .. } => source.kind() == std::io::ErrorKind::StorageFull,
            _ => false,
        }
    }
}

/// Longest wait for the writer to take or answer a read, before [`StoreError::Busy`].
pub const STORE_TIMEOUT: Duration = Duration::from_secs(10);

/// Operations queued for the writer at most; past that, sessions hold their writes.
pub const QUEUE_CAPACITY: usize = 4096;

/// Name of the recordings folder in the data directory.
pub const RECORDINGS_DIR: &str = "recordings";

type Call = Box<dyn FnOnce(&mut Database) + Send>;

enum Op {
    Persist(Persist),
    Call(Call),
    /// Try again to store the runs the database refused.
    Retry,
}

/// How often the writer tries again to store the runs the database refused.
pub const RETRY_EVERY: Duration = Duration::from_secs(2);

/// Refused runs kept in memory at most; past that the oldest is dropped (and logged).
pub const MAX_UNSAVED: usize = 64;

/// Finished runs the database refused, oldest first, each with the reason: kept in memory,
/// listed by the API and retried every [`RETRY_EVERY`] until they are stored.
type Unsaved = Arc<Mutex<VecDeque<(RunReport, String)>>>;

/// Uploaded missions the database refused, oldest first, each with its time (Unix ms) and the
/// reason: kept in memory, found by look-ups and retried with the runs. While any mission or
/// run waits here, uploads are refused ([`Store::refusing_uploads`]).
type UnsavedMissions = Arc<Mutex<VecDeque<(Arc<StoredMission>, u64, String)>>>;

fn lock<T>(held: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    held.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Counters of the writer, for `/metrics`.
#[derive(Debug, Default)]
pub struct StoreStats {
    /// Writes that failed (logged with their reason).
    pub write_errors: AtomicU64,
    /// Recording samples dropped because the writer was behind.
    pub dropped_records: AtomicU64,
    /// Stored runs whose report does not read back, among those read since the start.
    pub damaged_runs: AtomicU64,
}

/// Recordings named at most by the note on recordings without a run.
const ORPHANS_NAMED: usize = 8;

/// The note on recordings of the recordings folder that belong to no stored run, if any.
fn orphans_note(orphans: &[String]) -> Option<String> {
    if orphans.is_empty() {
        return None;
    }
    let mut names = orphans[..orphans.len().min(ORPHANS_NAMED)].join(", ");
    if orphans.len() > ORPHANS_NAMED {
        names.push_str(&format!(" and {} more", orphans.len() - ORPHANS_NAMED));
    }
    Some(format!(
        "{} recording(s) in the recordings folder belong to no stored run (the daemon stopped during those runs without ending them, e.g. killed): {names}; each replays with --robot NAME=replay:FILE, and this note goes once they are moved out of the folder",
        orphans.len()
    ))
}

/// The file name of run `run`'s recording in the recordings folder.
fn recording_name(run: &str) -> String {
    format!("{run}.mcap")
}

/// The store: a handle to the writer thread. Cheap to clone.
#[derive(Clone)]
pub struct Store {
    queue: mpsc::Sender<Op>,
    recordings: Arc<PathBuf>,
    stats: Arc<StoreStats>,
    stopped: watch::Receiver<bool>,
    unsaved: Unsaved,
    unsaved_missions: UnsavedMissions,
    notes: Arc<Vec<String>>,
    left_at_shutdown: Arc<HashMap<String, (String, MissionId)>>,
}

/// Room for one write in the writer's queue.
pub struct WritePermit(mpsc::OwnedPermit<Op>);

impl WritePermit {
    /// Queues `write`.
    pub fn send(self, write: Persist) {
        self.0.send(Op::Persist(write));
    }
}

/// Why the writer's queue did not take a write.
#[derive(Debug)]
pub enum Rejected {
    /// The queue is full; the write is handed back.
    Full(Persist),
    /// The writer has stopped.
    Closed,
}

impl Store {
    /// Opens the data directory `root` (creating it and its recordings folder if needed),
    /// opens and checks the database (at most `max_database_bytes` large, if set), and starts
    /// the writer thread. A database missing beside recordings is warned of and reported by
    /// [`Self::problems`].
    pub fn open(root: &Path, max_database_bytes: Option<u64>) -> Result<Self, StoreError> {
        Self::open_with_queue(root, max_database_bytes, QUEUE_CAPACITY)
    }

    /// [`Store::open`] with a queue of `capacity` operations (at least 1).
    pub fn open_with_queue(
        root: &Path,
        max_database_bytes: Option<u64>,
        capacity: usize,
    ) -> Result<Self, StoreError> {
        let recordings = root.join(RECORDINGS_DIR);
        let new_history = !root.join(db::DATABASE_FILE).exists();
        std::fs::create_dir_all(&recordings).map_err(|source| StoreError::Io {
            what: "cannot create the data directory",
            source,
        })?;
        let mut notes = Vec::new();
        let mut files = std::fs::read_dir(&recordings)
            .map_err(|source| StoreError::Io {
                what: "cannot read the recordings folder",
                source,
            })?
            .filter_map(Result::ok)
            .filter_map(|entry| entry.file_name().into_string().ok())
            .filter(|name| name.ends_with(".mcap"))
            .collect::<Vec<_>>();
        files.sort();
        if new_history && !files.is_empty() {
            let note = format!(
                "no run history database ({}) was found, but the recordings folder holds {} recording(s): a new, empty history was started and the reports of those runs are not in it",
                db::DATABASE_FILE,
                files.len()
            );
            tracing::warn!("{note}");
            notes.push(note);
        }
        let db = Database::open(root, max_database_bytes)?;
        let left_at_shutdown = Arc::new(db.left_at_shutdown()?);
        if !new_history {
            let runs = db.run_ids()?;
            let orphans: Vec<_> = files
                .into_iter()
                .filter(|name| !runs.contains(name.trim_end_matches(".mcap")))
                .collect();
            if let Some(note) = orphans_note(&orphans) {
                tracing::warn!("{note}");
                notes.push(note);
            }
        }
        let (queue, ops) = mpsc::channel(capacity.max(1));
        let (stopped_tx, stopped) = watch::channel(false);
        let stats = Arc::new(StoreStats::default());
        let unsaved = Unsaved::default();
        let unsaved_missions = UnsavedMissions::default();
        let writer = Writer {
            unsaved_missions: unsaved_missions.clone(),
            db,
            recordings: recordings.clone(),
            open: HashMap::new(),
            stats: stats.clone(),
            unsaved: unsaved.clone(),
        };
        std::thread::Builder::new()
            .name("waylink-store".into())
            .spawn(move || {
                writer.run(ops);
                stopped_tx.send_replace(true);
            })
            .map_err(|source| StoreError::Io {
                what: "cannot start the store's writer thread",
                source,
            })?;
        let ticker = queue.downgrade();
        std::thread::Builder::new()
            .name("waylink-store-retry".into())
            .spawn(move || {
                loop {
                    std::thread::sleep(RETRY_EVERY);
                    let Some(queue) = ticker.upgrade() else {
                        return;
                    };
                    let _ = queue.try_send(Op::Retry);
                }
            })
            .map_err(|source| StoreError::Io {
                what: "cannot start the store's retry thread",
                source,
            })?;
        Ok(Self {
            queue,
            recordings: Arc::new(recordings),
            stats,
            stopped,
            unsaved,
            unsaved_missions,
            notes: Arc::new(notes),
            left_at_shutdown,
        })
    }

    /// What is wrong with the history, in sentences, for `/healthz` (empty when all is well):
    /// what was found at start, and finished runs not saved yet.
    pub fn problems(&self) -> Vec<String> {
        let mut problems = (*self.notes).clone();
        let missions = lock(&self.unsaved_missions);
        if let Some((_, _, reason)) = missions.back() {
            problems.push(format!(
                "{} uploaded mission(s) not stored, kept in memory and retried every {} s (uploads are refused meanwhile): {reason}",
                missions.len(),
                RETRY_EVERY.as_secs()
            ));
        }
        drop(missions);
        let unsaved = lock(&self.unsaved);
        if let Some((_, reason)) = unsaved.back() {
            problems.push(format!(
                "{} finished run(s) not saved, kept in memory and retried every {} s: {reason}",
                unsaved.len(),
                RETRY_EVERY.as_secs()
            ));
        }
        problems
    }

    /// Why a new mission would not be stored now, if it would not: the database refused
    /// missions or runs that are held to be retried (a full disk, or `database_max_mib`
    /// reached). Reads memory only, so an upload checks it without waiting for the disk.
    pub fn refusing_uploads(&self) -> Option<String> {
        let missions = lock(&self.unsaved_missions);
        let runs = lock(&self.unsaved);
        let reason = missions
            .back()
            .map(|(_, _, reason)| reason)
            .or(runs.back().map(|(_, reason)| reason))?;
        Some(format!(
            "the run history cannot store a new mission now ({reason}); nothing was sent to the robot: free disk space or raise database_max_mib, then upload again"
        ))
    }

    /// Robot `robot`'s run (id, mission) that ended with the daemon's last shutdown, if that
    /// was its latest run when the store opened.
    pub fn left_at_shutdown(&self, robot: &str) -> Option<(String, MissionId)> {
        self.left_at_shutdown.get(robot).cloned()
    }

    /// Finished runs not saved yet.
    pub fn unsaved_count(&self) -> usize {
        lock(&self.unsaved).len()
    }

    /// The folder of the runs' MCAP recordings.
    pub fn recordings_dir(&self) -> &Path {
        &self.recordings
    }

    /// The writer's counters.
    pub fn stats(&self) -> &StoreStats {
        &self.stats
    }

    /// Queues `write` if there is room; gives it back if the queue is full.
    pub fn try_persist(&self, write: Persist) -> Result<(), Rejected> {
        match self.queue.try_reserve() {
            Ok(permit) => {
                permit.send(Op::Persist(write));
                Ok(())
            }
            Err(mpsc::error::TrySendError::Full(())) => Err(Rejected::Full(write)),
            Err(mpsc::error::TrySendError::Closed(())) => Err(Rejected::Closed),
        }
    }

    /// Waits for room in the queue (`None` once the writer has stopped). Waiters are served
    /// in the order they started waiting.
    pub async fn reserve(&self) -> Option<WritePermit> {
        self.queue
            .clone()
            .reserve_owned()
            .await
            .ok()
            .map(WritePermit)
    }

    /// Counts a recording sample dropped because the writer was behind.
    pub fn count_dropped_record(&self) {
        self.stats.dropped_records.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a write the session could not keep (the writer stalled far too long).
    pub fn count_lost_write(&self) {
        self.stats.write_errors.fetch_add(1, Ordering::Relaxed);
    }

    /// Runs `f` on the writer thread, after every write queued before it, and returns its
    /// answer; [`StoreError::Busy`] if the writer does not get to it within [`STORE_TIMEOUT`].
    pub async fn call<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Database) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, StoreError> {
        let (reply, answer) = oneshot::channel();
        let call: Call = Box::new(move |db| {
            let _ = reply.send(f(db));
        });
        let asked = async {
            self.queue
                .send(Op::Call(call))
                .await
                .map_err(|_| StoreError::Closed)?;
            answer.await.map_err(|_| StoreError::Closed)?
        };
        tokio::time::timeout(STORE_TIMEOUT, asked)
            .await
            .map_err(|_| StoreError::Busy)?
    }

    /// Every run, oldest first, optionally of one robot; damaged rows marked as such, and the
    /// runs not saved yet among them.
    pub async fn runs(&self, robot: Option<String>) -> Result<Vec<StoredRun>, StoreError> {
        let unsaved = self.unsaved.clone();
        self.call(move |db| {
            let mut runs = db.runs(robot.as_deref())?;
            runs.extend(
                lock(&unsaved)
                    .iter()
                    .filter(|(report, _)| robot.as_ref().is_none_or(|r| *r == report.robot))
                    .map(|(report, reason)| StoredRun::Unsaved {
                        report: Box::new(report.clone()),
                        reason: reason.clone(),
                    }),
            );
            runs.sort_by_key(StoredRun::started_at_ms);
            Ok(runs)
        })
        .await
    }

    /// One run, stored or not saved yet.
    pub async fn run(&self, id: String) -> Result<Option<StoredRun>, StoreError> {
        let unsaved = self.unsaved.clone();
        self.call(move |db| match db.run(&id)? {
            Some(run) => Ok(Some(run)),
            None => Ok(lock(&unsaved)
                .iter()
                .find(|(report, _)| report.id.as_str() == id)
                .map(|(report, reason)| StoredRun::Unsaved {
                    report: Box::new(report.clone()),
                    reason: reason.clone(),
                })),
        })
        .await
    }

    /// Deletes a run (stored or not saved yet) and its recording; false if there was none.
    pub async fn delete_run(&self, id: String) -> Result<bool, StoreError> {
        let unsaved = self.unsaved.clone();
        let recordings = self.recordings.clone();
        self.call(move |db| {
            let run = match db.delete_run(&id)? {
                Some(run) => Some(run),
                None => {
                    let mut unsaved = lock(&unsaved);
                    unsaved
                        .iter()
                        .position(|(report, _)| report.id.as_str() == id)
                        .and_then(|i| unsaved.remove(i))
                        .map(|(report, reason)| StoredRun::Unsaved {
                            report: Box::new(report),
                            reason,
                        })
                }
            };
            let Some(run) = run else {
                return Ok(false);
            };
            let file = match &run {
                StoredRun::Report(report) | StoredRun::Unsaved { report, .. } => {
                    report.recording.clone()
                }
                StoredRun::Damaged(damaged) => Some(recording_name(&damaged.id)),
            };
            if let Some(file) = file {
                match std::fs::remove_file(recordings.join(&file)) {
                    Err(error) if error.kind() != std::io::ErrorKind::NotFound => {
                        tracing::warn!(%file, %error, "cannot delete the recording of a deleted run");
                    }
                    _ => {}
                }
            }
            Ok(true)
        })
        .await
    }

    /// A mission uploaded earlier, by id.
    pub async fn mission(&self, id: MissionId) -> Result<Option<StoredMission>, StoreError> {
        let unsaved = self.unsaved_missions.clone();
        self.call(move |db| match db.mission(id)? {
            Some(mission) => Ok(Some(mission)),
            None => Ok(lock(&unsaved)
                .iter()
                .find(|(mission, _, _)| mission.mission_id == id)
                .map(|(mission, _, _)| (**mission).clone())),
        })
        .await
    }

    /// Number of stored runs.
    pub async fn run_count(&self) -> Result<usize, StoreError> {
        self.call(|db| db.run_count()).await
    }

    /// The upload outcomes of a robot, oldest first.
    pub async fn uploads(&self, robot: String) -> Result<Vec<UploadRecord>, StoreError> {
        self.call(move |db| db.uploads(&robot)).await
    }

    /// Link state changes of a robot, oldest first: (state, reason).
    pub async fn link_events(
        &self,
        robot: String,
    ) -> Result<Vec<(String, Option<String>)>, StoreError> {
        self.call(move |db| db.link_events(&robot)).await
    }

    /// Stores a new calibration; answers it with its id.
    pub async fn add_calibration(
        &self,
        mut calibration: Calibration,
    ) -> Result<Calibration, StoreError> {
        self.call(move |db| {
            db.add_calibration(&mut calibration)?;
            Ok(calibration)
        })
        .await
    }

    /// Stores a calibration's new state.
    pub async fn save_calibration(&self, calibration: Calibration) -> Result<(), StoreError> {
        self.call(move |db| db.save_calibration(&calibration)).await
    }

    /// A calibration, by id.
    pub async fn calibration(&self, id: u64) -> Result<Option<Calibration>, StoreError> {
        self.call(move |db| db.calibration(id)).await
    }

    /// The calibrations of a robot, oldest first.
    pub async fn calibrations(&self, robot: String) -> Result<Vec<Calibration>, StoreError> {
        self.call(move |db| db.calibrations(&robot)).await
    }

    /// Closes this handle and waits (at most `limit`) for the writer to finish what was queued,
    /// once every other handle is gone too.
    pub async fn close(self, limit: Duration) {
        let mut stopped = self.stopped.clone();
        drop(self);
        let _ = tokio::time::timeout(limit, stopped.wait_for(|s| *s)).await;
    }
}

/// The writer thread's state.
struct Writer {
    db: Database,
    recordings: PathBuf,
    open: HashMap<RunId, Recorder>,
    stats: Arc<StoreStats>,
    unsaved: Unsaved,
    unsaved_missions: UnsavedMissions,
}

impl Writer {
    fn run(mut self, mut ops: mpsc::Receiver<Op>) {
        while let Some(op) = ops.blocking_recv() {
            match op {
                Op::Persist(write) => {
                    if let Err(error) = self.persist(write) {
                        self.stats.write_errors.fetch_add(1, Ordering::Relaxed);
                        tracing::error!(%error, "store write failed");
                    }
                }
                Op::Call(call) => {
                    call(&mut self.db);
                    self.stats
                        .damaged_runs
                        .store(self.db.damaged_runs() as u64, Ordering::Relaxed);
                }
                Op::Retry => self.retry_unsaved(),
            }
        }
        self.retry_unsaved();
        for (mission, _, reason) in lock(&self.unsaved_missions).drain(..) {
            tracing::error!(mission = %mission.mission_id, %reason, "the daemon stops with an uploaded mission not stored");
        }
        for (report, reason) in lock(&self.unsaved).drain(..) {
            tracing::error!(run = %report.id, %reason, "the daemon stops with a finished run not saved");
        }
    }

    /// Stores `report`; if the database refuses it, keeps it to retry.
    fn save_run(&mut self, report: RunReport) -> Result<(), StoreError> {
        let Err(error) = self.db.add_run(&report) else {
            return Ok(());
        };
        let mut unsaved = lock(&self.unsaved);
        if unsaved.len() >= MAX_UNSAVED
            && let Some((dropped, _)) = unsaved.pop_front()
        {
            self.stats.write_errors.fetch_add(1, Ordering::Relaxed);
            tracing::error!(run = %dropped.id, "too many runs not saved: the oldest is given up");
        }
        tracing::error!(run = %report.id, %error, "run not saved: kept in memory and retried");
        unsaved.push_back((report, error.to_string()));
        Err(error)
    }

    /// Stores `mission`; if the database refuses it, keeps it to retry.
    fn save_mission(&mut self, mission: Arc<StoredMission>, at_ms: u64) -> Result<(), StoreError> {
        let Err(error) = self.db.add_mission(&mission, at_ms) else {
            return Ok(());
        };
        let mut unsaved = lock(&self.unsaved_missions);
        if unsaved.len() >= MAX_UNSAVED
            && let Some((dropped, _, _)) = unsaved.pop_front()
        {
            self.stats.write_errors.fetch_add(1, Ordering::Relaxed);
            tracing::error!(mission = %dropped.mission_id, "too many missions not stored: the oldest is given up");
        }
        tracing::error!(mission = %mission.mission_id, %error, "mission not stored: kept in memory and retried; uploads are refused meanwhile");
        unsaved.push_back((mission, at_ms, error.to_string()));
        Err(error)
    }

    /// Tries again to store the missions, then the runs, the database refused, oldest first,
    /// until one fails.
    fn retry_unsaved(&mut self) {
        let mut missions = lock(&self.unsaved_missions);
        while let Some((mission, at_ms, reason)) = missions.front_mut() {
            match self.db.add_mission(mission, *at_ms) {
                Ok(()) => {
                    tracing::info!(mission = %mission.mission_id, "mission stored on retry");
                    missions.pop_front();
                }
                Err(error) => {
                    *reason = error.to_string();
                    return;
                }
            }
        }
        drop(missions);
        let mut unsaved = lock(&self.unsaved);
        while let Some((report, reason)) = unsaved.front_mut() {
            match self.db.add_run(report) {
                Ok(()) => {
                    tracing::info!(run = %report.id, "run saved on retry");
                    unsaved.pop_front();
                }
                Err(error) => {
                    *reason = error.to_string();
                    return;
                }
            }
        }
    }

    fn persist(&mut self, write: Persist) -> Result<(), StoreError> {
        match write {
            Persist::Mission { mission, at_ms } => self.save_mission(mission, at_ms),
            Persist::Upload { record, at_ms } => self.db.add_upload(&record, at_ms),
            Persist::LinkEvent {
                robot,
                state,
                reason,
                at_ms,
            } => self
                .db
                .add_link_event(&robot, state, reason.as_deref(), at_ms),
            Persist::OpenRecording {
                run,
                robot,
                mission,
                hello,
                at_ns,
            } => {
                let file = self.recordings.join(recording_name(run.as_str()));
                let recorder = Recorder::create(
                    &file,
                    &robot,
                    &mission,
                    hello.as_deref(),
                    at_ns,
                    RecordingLimits::default(),
                )?;
                self.open.insert(run, recorder);
                Ok(())
            }
            Persist::Record { run, at_ns, entry } => {
                if let Some(recorder) = self.open.get_mut(&run) {
                    record(recorder, at_ns, entry);
                }
                Ok(())
            }
            Persist::FinishRun { mut report, at_ns } => {
                if let Some(recorder) = self.open.remove(&report.id) {
                    match recorder.finish(at_ns) {
                        Ok((path, limited)) => {
                            report.recording =
                                path.file_name().map(|f| f.to_string_lossy().into_owned());
                            report.recording_limited = limited;
                        }
                        Err(error) => {
                            self.stats.write_errors.fetch_add(1, Ordering::Relaxed);
                            tracing::error!(%error, "cannot finish the recording");
                        }
                    }
                }
                self.save_run(*report)
            }
        }
    }
}

fn record(recorder: &mut Recorder, at_ns: u64, entry: RecordEntry) {
    match entry {
        RecordEntry::Rx(bytes) => recorder.rx(at_ns, &bytes),
        RecordEntry::Tx(bytes) => recorder.tx(at_ns, &bytes),
        RecordEntry::Pose(pose) => recorder.pose(at_ns, &pose),
        RecordEntry::Event(event) => {
            recorder.event(at_ns, &serde_json::to_value(&*event).unwrap_or_default())
        }
        RecordEntry::LinkStats(stats) => {
            recorder.link_stats(at_ns, &serde_json::to_value(*stats).unwrap_or_default())
        }
    }
}
