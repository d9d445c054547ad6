//! Mission transfer: the ground's [`MissionUploader`] and the robot's [`MissionReceiver`].
//!
//! ```text
//! ground                                   robot
//!   MissionBegin{id, count, crc}  ───────▶  stage (previous mission stays active)
//!                                 ◀───────  MissionBeginAck{id, refusal}
//!   MissionChunk{id, k, points}   ───────▶  (up to `window` chunks in flight)
//!                                 ◀───────  MissionChunkAck{id, next_missing, received}
//!   … a chunk shown missing once a later one arrived is resent at once; before the tail,
//!   one unacknowledged for an adaptive timeout too …
//!   MissionCommit{id}             ───────▶  verify count + CRC-32, switch in one step
//!                                 ◀───────  MissionCommitAck{id, refusal}
//! ```
//!
//! The commit goes out right behind the last chunk and, while chunks are unacknowledged,
//! again after each commit timeout: its answer completes the upload or names the first chunk
//! the robot lacks, which is resent (docs/PROTOCOL.md, "Mission transfer").
//!
//! Every message is idempotent: a repeated Begin, chunk or commit for a mission being staged
//! or already active is answered again without changing anything, so the uploader can resend
//! anything whose answer was lost.

use crate::message::{
    CHUNK_POINTS, GroundMessage, MissionRefusal, MissionState, MissionSummary, Point, RobotMessage,
};
use crate::retry::Millis;

const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Largest mission the protocol can describe (the count is a `u16`).
pub const MAX_MISSION_POINTS: usize = u16::MAX as usize;
const MAX_CHUNKS: usize = MAX_MISSION_POINTS.div_ceil(CHUNK_POINTS);

/// CRC-32/ISO-HDLC over the waypoints, each as `x` then `y`, little-endian IEEE-754 `f32`.
pub fn mission_crc(points: &[Point]) -> u32 {
    let mut digest = CRC32.digest();
    for point in points {
        digest.update(&point.x.to_le_bytes());
        digest.update(&point.y.to_le_bytes());
    }
    digest.finalize()
}

/// Number of chunks a mission of `count` waypoints is sent in.
pub fn chunk_count(count: usize) -> usize {
    count.div_ceil(CHUNK_POINTS)
}

/// Received-chunk bitmap of a staged mission.
#[derive(Clone)]
struct ChunkSet {
    words: [u32; MAX_CHUNKS.div_ceil(32)],
}

impl ChunkSet {
    const EMPTY: Self = Self {
        words: [0; MAX_CHUNKS.div_ceil(32)],
    };

    fn contains(&self, chunk: usize) -> bool {
        self.words[chunk / 32] & (1 << (chunk % 32)) != 0
    }

    fn insert(&mut self, chunk: usize) {
        self.words[chunk / 32] |= 1 << (chunk % 32);
    }

    /// First chunk below `total` not yet received.
    fn first_missing(&self, total: usize) -> usize {
        (0..total)
            .find(|&chunk| !self.contains(chunk))
            .unwrap_or(total)
    }
}

/// Result of feeding a message to the [`MissionReceiver`].
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    /// The answer to send back, if any.
    pub reply: Option<RobotMessage>,
    /// True if a new mission was just switched in.
    pub switched: bool,
}

impl Received {
    fn reply(message: RobotMessage) -> Self {
        Self {
            reply: Some(message),
            switched: false,
        }
    }
}

/// The robot's end of mission transfer, holding the active mission and one being staged.
///
/// `N` is the storage for each of the two lists; the announced capacity may be smaller.
/// Allocation-free: on a microcontroller it can live in a `static`.
pub struct MissionReceiver<const N: usize> {
    capacity: u16,
    staging_timeout_ms: u32,
    active: heapless::Vec<Point, N>,
    active_id: u32,
    active_crc: u32,
    staging: heapless::Vec<Point, N>,
    staging_id: u32,
    staging_count: u16,
    staging_crc: u32,
    staging_chunks: ChunkSet,
    last_activity: Millis,
}

/// Default time after which an upload that went quiet is dropped, ms.
pub const DEFAULT_STAGING_TIMEOUT_MS: u32 = 10_000;

impl<const N: usize> MissionReceiver<N> {
    /// A receiver announcing `capacity` waypoints (at most `N`) with no mission loaded.
    pub fn new(capacity: u16, staging_timeout_ms: u32) -> Self {
        Self {
            capacity: capacity.min(N.min(MAX_MISSION_POINTS) as u16),
            staging_timeout_ms,
            active: heapless::Vec::new(),
            active_id: 0,
            active_crc: 0,
            staging: heapless::Vec::new(),
            staging_id: 0,
            staging_count: 0,
            staging_crc: 0,
            staging_chunks: ChunkSet::EMPTY,
            last_activity: 0,
        }
    }

    /// The waypoint capacity announced to the ground.
    pub fn capacity(&self) -> u16 {
        self.capacity
    }

    /// The active mission's waypoints (empty if none).
    pub fn mission(&self) -> &[Point] {
        &self.active
    }

    /// The active mission's id, 0 if none.
    pub fn mission_id(&self) -> u32 {
        self.active_id
    }

    /// What the robot holds, for heartbeats.
    pub fn summary(&self, state: MissionState) -> MissionSummary {
        MissionSummary {
            mission_id: self.active_id,
            count: self.active.len() as u16,
            crc: self.active_crc,
            state,
        }
    }

    /// Forgets the active mission.
    pub fn clear(&mut self) {
        self.active.clear();
        self.active_id = 0;
        self.active_crc = 0;
    }

    /// Drops a staged upload that has been quiet for longer than the staging timeout.
    pub fn poll(&mut self, now: Millis) {
        if self.staging_id != 0
            && now.saturating_sub(self.last_activity) > u64::from(self.staging_timeout_ms)
        {
            self.staging_id = 0;
        }
    }

    /// Handles a ground message. `busy` is true while the robot drives a mission, when new
    /// uploads are refused. Messages other than mission transfer are ignored.
    pub fn on_message(&mut self, now: Millis, message: &GroundMessage, busy: bool) -> Received {
        match *message {
            GroundMessage::MissionBegin {
                mission_id,
                count,
                crc,
            } => Received::reply(RobotMessage::MissionBeginAck {
                mission_id,
                refusal: self.begin(now, mission_id, count, crc, busy).err(),
            }),
            GroundMessage::MissionChunk {
                mission_id,
                chunk,
                ref points,
            } => self.chunk(now, mission_id, chunk, points),
            GroundMessage::MissionCommit { mission_id } => {
                let result = self.commit(now, mission_id, busy);
                Received {
                    reply: Some(RobotMessage::MissionCommitAck {
                        mission_id,
                        refusal: result.err(),
                    }),
                    switched: result == Ok(true),
                }
            }
            GroundMessage::MissionCancel { mission_id } => {
                if mission_id == self.staging_id {
                    self.staging_id = 0;
                }
                Received {
                    reply: None,
                    switched: false,
                }
            }
            _ => Received {
                reply: None,
                switched: false,
            },
        }
    }

    fn begin(
        &mut self,
        now: Millis,
        id: u32,
        count: u16,
        crc: u32,
        busy: bool,
    ) -> Result<(), MissionRefusal> {
        if id != 0 && id == self.active_id {
            return Ok(());
        }
        if id != 0 && id == self.staging_id {
            self.last_activity = now;
            return Ok(());
        }
        if busy {
            return Err(MissionRefusal::Busy);
        }
        if count > self.capacity {
            return Err(MissionRefusal::OverCapacity {
                capacity: self.capacity,
            });
        }
        if count < 2 {
            return Err(MissionRefusal::TooFew);
        }
        if id == 0 {
            return Err(MissionRefusal::UnknownMission);
        }
        self.staging_id = id;
        self.staging_count = count;
        self.staging_crc = crc;
        self.staging_chunks = ChunkSet::EMPTY;
        self.staging.clear();
        self.staging
            .resize(usize::from(count), Point { x: 0.0, y: 0.0 })
            .ok();
        self.last_activity = now;
        Ok(())
    }

    fn chunk(&mut self, now: Millis, id: u32, chunk: u16, points: &[Point]) -> Received {
        if id != 0 && id == self.active_id {
            let total = chunk_count(self.active.len()) as u16;
            return Received::reply(RobotMessage::MissionChunkAck {
                mission_id: id,
                next_missing: total,
                received: 0,
            });
        }
        if id == 0 || id != self.staging_id {
            return Received {
                reply: None,
                switched: false,
            };
        }
        let count = usize::from(self.staging_count);
        let total = chunk_count(count);
        let index = usize::from(chunk);
        let start = index * CHUNK_POINTS;
        let expected_len = CHUNK_POINTS.min(count.saturating_sub(start));
        if index < total && points.len() == expected_len {
            self.staging[start..start + expected_len].copy_from_slice(points);
            self.staging_chunks.insert(index);
            self.last_activity = now;
        }
        let next_missing = self.staging_chunks.first_missing(total);
        let received = (0..32)
            .filter(|bit| {
                let chunk = next_missing + 1 + bit;
                chunk < total && self.staging_chunks.contains(chunk)
            })
            .fold(0u32, |bits, bit| bits | (1 << bit));
        Received::reply(RobotMessage::MissionChunkAck {
            mission_id: id,
            next_missing: next_missing as u16,
            received,
        })
    }

    /// `Ok(true)` when a new mission was switched in, `Ok(false)` when it already was. A
    /// commit for the staged mission is activity, refused or not: the ground commits to ask
    /// which chunk is missing while it resends.
    fn commit(&mut self, now: Millis, id: u32, busy: bool) -> Result<bool, MissionRefusal> {
        if id != 0 && id == self.active_id {
            return Ok(false);
        }
        if id == 0 || id != self.staging_id {
            return Err(MissionRefusal::UnknownMission);
        }
        self.last_activity = now;
        if busy {
            return Err(MissionRefusal::Busy);
        }
        let total = chunk_count(usize::from(self.staging_count));
        let first_missing = self.staging_chunks.first_missing(total);
        if first_missing < total {
            return Err(MissionRefusal::Incomplete {
                first_missing_chunk: first_missing as u16,
            });
        }
        self.staging_id = 0;
        if let Some(index) = self
            .staging
            .iter()
            .position(|p| !p.x.is_finite() || !p.y.is_finite())
        {
            return Err(MissionRefusal::InvalidPoint {
                index: index as u16,
            });
        }
        let actual = mission_crc(&self.staging);
        if actual != self.staging_crc {
            return Err(MissionRefusal::CrcMismatch { actual });
        }
        core::mem::swap(&mut self.active, &mut self.staging);
        self.active_id = id;
        self.active_crc = actual;
        Ok(true)
    }
}

#[cfg(feature = "alloc")]
pub use uploader::*;

#[cfg(feature = "alloc")]
mod uploader {
    use alloc::vec::Vec;

    use super::*;
    use crate::retry::{Pending, RetryPolicy, RttEstimator};

    /// Settings of a [`MissionUploader`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct UploadConfig {
        /// Retransmission timing and limits, per message.
        pub retry: RetryPolicy,
        /// Chunks in flight at once.
        pub window: u8,
        /// Chunks sent after a missing one and acknowledged before it is resent without
        /// waiting for its timeout (as TCP's duplicate-ack threshold). On a link that keeps
        /// the order of frames, as a serial line or TCP does, one is proof of the loss.
        pub fast_resend_after: u8,
    }

    impl Default for UploadConfig {
        /// 8 chunks in flight, fast resend after 1, the default [`RetryPolicy`].
        fn default() -> Self {
            Self {
                retry: RetryPolicy::default(),
                window: 8,
                fast_resend_after: 1,
            }
        }
    }

    /// Why an upload did not complete.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
    #[non_exhaustive]
    pub enum UploadError {
        /// The robot refused the mission.
        #[error("robot refused the mission: {0:?}")]
        Refused(MissionRefusal),
        /// The mission exceeds the robot's announced capacity; nothing was sent.
        #[error("mission has {count} waypoints, the robot holds at most {capacity}")]
        OverCapacity {
            /// Waypoints in the mission.
            count: usize,
            /// Robot's capacity.
            capacity: u16,
        },
        /// Fewer than two waypoints.
        #[error("a mission needs at least 2 waypoints, got {count}")]
        TooFew {
            /// Waypoints in the mission.
            count: usize,
        },
        /// A message went unanswered after every retry.
        #[error("no answer to {stage} after {attempts} attempts")]
        Timeout {
            /// Which stage stalled: "begin", "chunk" or "commit".
            stage: &'static str,
            /// Transmissions made.
            attempts: u8,
        },
        /// The upload was cancelled by the caller.
        #[error("upload cancelled")]
        Cancelled,
    }

    /// Where an upload stands.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum UploadStatus {
        /// No upload was started.
        Idle,
        /// Transfer under way.
        Uploading {
            /// Mission id.
            mission_id: u32,
            /// Waypoints acknowledged by the robot so far.
            acked: usize,
            /// Waypoints in the mission.
            total: usize,
        },
        /// The robot verified and switched in the mission.
        Completed {
            /// Mission id.
            mission_id: u32,
            /// Time from start to the commit acknowledgement, ms.
            elapsed_ms: u64,
        },
        /// The upload gave up; the robot keeps its previous mission.
        Failed {
            /// Mission id.
            mission_id: u32,
            /// Why.
            error: UploadError,
        },
    }

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Phase {
        Begin,
        Chunks,
        Commit,
        Finished,
    }

    #[derive(Debug, Clone, Copy, Default)]
    struct ChunkState {
        pending: Pending,
        acked: bool,
        /// Transmission order of its latest transmission.
        order: u32,
        /// Transmission order of its earliest transmission that may still arrive: the first,
        /// or a resend made on proof that the ones before it were lost. An acknowledgement
        /// of the chunk says that a transmission at least this late got through.
        floor: u32,
        /// Proven lost by a commit refused as incomplete at this chunk: resend at once.
        lost: bool,
    }

    /// The ground's end of mission transfer: one upload at a time.
    pub struct MissionUploader {
        config: UploadConfig,
        /// Round trips of begin and commit: small frames on an otherwise idle link.
        control_rtt: RttEstimator,
        /// Round trips of chunks, which queue behind each other on the wire.
        chunk_rtt: RttEstimator,
        mission_id: u32,
        points: Vec<Point>,
        crc: u32,
        phase: Phase,
        control: Pending,
        chunks: Vec<ChunkState>,
        transmissions: u32,
        /// The highest [`ChunkState::floor`] of the chunks acknowledged: a transmission at
        /// least this late got through.
        highest_acked_order: u32,
        /// Chunks below this index are reported on by the latest acknowledgement (the
        /// cumulative part and the 32 bits after it); one above may have arrived unreported.
        reported_until: usize,
        last_progress: Millis,
        /// Shortest chunk round trip measured, ms: a chunk on an empty wire.
        min_chunk_rtt_ms: Option<u64>,
        /// Commits sent in this upload.
        commits_sent: u32,
        /// Transmission order of the first commit sent since the last answer to one: a
        /// refusal as incomplete speaks of the chunks sent before it.
        commit_floor: u32,
        /// True if a commit was sent since the last answer while chunks were unacknowledged
        /// (its round trip holds their queue, so it is not a sample of a small frame's).
        commit_behind_chunks: bool,
        started_at: Millis,
        status: UploadStatus,
        retransmissions: u64,
        cancel_pending: bool,
    }

    impl MissionUploader {
        /// An idle uploader.
        pub fn new(config: UploadConfig) -> Self {
            Self {
                config,
                control_rtt: RttEstimator::new(config.retry),
                chunk_rtt: RttEstimator::new(config.retry),
                mission_id: 0,
                points: Vec::new(),
                crc: 0,
                phase: Phase::Finished,
                control: Pending::default(),
                chunks: Vec::new(),
                transmissions: 0,
                highest_acked_order: 0,
                reported_until: 0,
                last_progress: 0,
                min_chunk_rtt_ms: None,
                commits_sent: 0,
                commit_floor: 0,
                commit_behind_chunks: false,
                started_at: 0,
                status: UploadStatus::Idle,
                retransmissions: 0,
                cancel_pending: false,
            }
        }

        /// Starts uploading `points` as mission `mission_id` (non-zero) to a robot holding at
        /// most `capacity` waypoints. Replaces any upload under way. A mission that cannot be
        /// accepted fails at once, before anything is sent.
        pub fn start(&mut self, now: Millis, mission_id: u32, points: Vec<Point>, capacity: u16) {
            let count = points.len();
            self.mission_id = mission_id;
            self.crc = mission_crc(&points);
            self.chunks = alloc::vec![ChunkState::default(); chunk_count(count)];
            self.points = points;
            self.control = Pending::default();
            self.transmissions = 0;
            self.highest_acked_order = 0;
            self.reported_until = 0;
            self.last_progress = now;
            self.commits_sent = 0;
            self.commit_behind_chunks = false;
            self.started_at = now;
            self.cancel_pending = false;
            self.phase = Phase::Begin;
            self.status = UploadStatus::Uploading {
                mission_id,
                acked: 0,
                total: count,
            };
            if count < 2 {
                self.fail(UploadError::TooFew { count });
            } else if count > usize::from(capacity) {
                self.fail(UploadError::OverCapacity { count, capacity });
            }
        }

        /// Gives up the upload under way; a cancel message is sent on the next poll.
        pub fn cancel(&mut self) {
            if self.phase != Phase::Finished {
                self.cancel_pending = true;
                self.fail(UploadError::Cancelled);
            }
        }

        /// Where the upload stands.
        pub fn status(&self) -> UploadStatus {
            self.status
        }

        /// The waypoints of the current (or last) upload.
        pub fn points(&self) -> &[Point] {
            &self.points
        }

        /// CRC-32 of the current (or last) upload's waypoints.
        pub fn crc(&self) -> u32 {
            self.crc
        }

        /// Messages resent since creation.
        pub fn retransmissions(&self) -> u64 {
            self.retransmissions
        }

        /// Smoothed round-trip time of begin and commit messages, ms.
        pub fn srtt_ms(&self) -> Option<f32> {
            self.control_rtt.srtt_ms()
        }

        /// Adds a round trip of a small frame measured elsewhere on this link (the
        /// heartbeats) to the estimator of begin and commit, which are small frames too: a
        /// lost begin is then resent after the link's measured timeout, not the initial guess.
        pub fn observe_round_trip(&mut self, rtt_ms: u64) {
            self.control_rtt.sample(rtt_ms);
        }

        fn fail(&mut self, error: UploadError) {
            self.phase = Phase::Finished;
            self.status = UploadStatus::Failed {
                mission_id: self.mission_id,
                error,
            };
        }

        /// The next message to send at `now`, if any. Call until it returns `None`, then again
        /// at [`poll_timeout`](Self::poll_timeout) or when a message arrives.
        pub fn poll_transmit(&mut self, now: Millis) -> Option<GroundMessage> {
            if core::mem::take(&mut self.cancel_pending) {
                return Some(GroundMessage::MissionCancel {
                    mission_id: self.mission_id,
                });
            }
            match self.phase {
                Phase::Finished => None,
                Phase::Begin => {
                    if self.control.exhausted(now, &self.control_rtt) {
                        self.fail(UploadError::Timeout {
                            stage: "begin",
                            attempts: self.control.attempts,
                        });
                        return None;
                    }
                    if now < self.control.due_at(&self.control_rtt) {
                        return None;
                    }
                    if self.control.attempts > 0 {
                        self.retransmissions += 1;
                    }
                    self.control.sent(now);
                    Some(GroundMessage::MissionBegin {
                        mission_id: self.mission_id,
                        count: self.points.len() as u16,
                        crc: self.crc,
                    })
                }
                Phase::Commit => self.poll_commit(now),
                Phase::Chunks => self.poll_chunk(now),
            }
        }

        /// A commit: the last message of an upload, or, while chunks are unacknowledged at the
        /// tail, a probe whose answer says whether the robot lacks one and which.
        fn send_commit(&mut self, now: Millis) -> GroundMessage {
            self.transmissions += 1;
            if self.control.attempts == 0 {
                self.commit_floor = self.transmissions;
            }
            if self.commits_sent > 0 {
                self.retransmissions += 1;
            }
            self.commits_sent += 1;
            self.commit_behind_chunks |= self.phase == Phase::Chunks;
            self.control.sent(now);
            GroundMessage::MissionCommit {
                mission_id: self.mission_id,
            }
        }

        fn poll_chunk(&mut self, now: Millis) -> Option<GroundMessage> {
            let tail = self.all_sent();
            let mut in_flight = 0usize;
            let mut resend = None;
            let mut fresh = None;
            for (index, chunk) in self.chunks.iter().enumerate() {
                if chunk.acked {
                    continue;
                }
                if chunk.pending.attempts == 0 {
                    fresh = fresh.or(Some(index));
                    continue;
                }
                in_flight += 1;
                // Lost for certain on a link that keeps the order of frames: the latest
                // acknowledgement could have reported it and a chunk sent after it got through.
                let overtaken = index < self.reported_until
                    && self.highest_acked_order
                        >= chunk.order + u32::from(self.config.fast_resend_after);
                // At the tail a commit asks the robot instead of a timer guessing.
                let timed_out = !tail && now >= self.chunk_due(chunk);
                if chunk.pending.attempts >= self.config.retry.max_attempts {
                    // Nothing left to send: its timeout, or a commit refused for want of it,
                    // ends the upload.
                    if chunk.lost || timed_out {
                        let attempts = chunk.pending.attempts;
                        self.fail(UploadError::Timeout {
                            stage: "chunk",
                            attempts,
                        });
                        return None;
                    }
                    continue;
                }
                let proven = chunk.lost || overtaken;
                if proven || timed_out {
                    resend = resend.or(Some((index, proven)));
                }
            }
            let (index, proven) = match (resend, fresh) {
                (Some((index, proven)), _) => {
                    self.retransmissions += 1;
                    if !proven {
                        // One resend per expiry, as TCP: the others' timers restart from now.
                        self.last_progress = now;
                    }
                    (index, proven)
                }
                (None, Some(index)) if in_flight < usize::from(self.config.window) => (index, true),
                (None, None) => return self.poll_commit(now),
                _ => return None,
            };
            self.transmissions += 1;
            let chunk = &mut self.chunks[index];
            chunk.pending.sent(now);
            chunk.order = self.transmissions;
            chunk.lost = false;
            if proven {
                // A first transmission, or the ones before are lost: only this one can arrive.
                chunk.floor = chunk.order;
            }
            let start = index * CHUNK_POINTS;
            let end = (start + CHUNK_POINTS).min(self.points.len());
            let points = heapless::Vec::from_slice(&self.points[start..end]).ok()?;
            Some(GroundMessage::MissionChunk {
                mission_id: self.mission_id,
                chunk: index as u16,
                points,
            })
        }

        /// The commit, once every chunk has been sent and none is proven lost: right behind
        /// the last chunk, and again after each commit timeout (restarted by every
        /// acknowledgement that makes progress, as the commit may wait behind chunks on the
        /// wire). Its answer ends the upload, or names the first chunk the robot lacks.
        fn poll_commit(&mut self, now: Millis) -> Option<GroundMessage> {
            let due = self.commit_due();
            if self.control.attempts >= self.config.retry.max_attempts && now >= due {
                self.fail(UploadError::Timeout {
                    stage: "commit",
                    attempts: self.control.attempts,
                });
                return None;
            }
            (now >= due).then(|| self.send_commit(now))
        }

        /// When the commit is (next) due. After a refusal as incomplete the chunk named is
        /// resent and its acknowledgement normally completes the upload, so the next commit
        /// before every chunk is acknowledged waits a commit timeout after the last progress.
        fn commit_due(&self) -> Millis {
            match self.control.sent_at {
                None if self.phase == Phase::Chunks && self.commits_sent > 0 => {
                    self.last_progress + self.control_rtt.timeout_ms(1)
                }
                None => 0,
                Some(at) => {
                    at.max(self.last_progress) + self.control_rtt.timeout_ms(self.control.attempts)
                }
            }
        }

        /// True once every chunk has been sent at least once: the tail of the transfer.
        fn all_sent(&self) -> bool {
            self.chunks.iter().all(|c| c.pending.attempts > 0)
        }

        /// When an unacknowledged chunk counts as lost before the tail: its timeout runs from
        /// its latest transmission or from the latest acknowledgement that made progress,
        /// whichever is later (as TCP restarts its timer on every new ack), so chunks queued
        /// behind others on a slow wire are not resent while the transfer flows.
        fn chunk_due(&self, chunk: &ChunkState) -> Millis {
            let sent_at = chunk.pending.sent_at.unwrap_or(0);
            sent_at.max(self.last_progress) + self.chunk_rtt.timeout_ms(chunk.pending.attempts)
        }

        /// The next instant at which [`poll_transmit`](Self::poll_transmit) may have something
        /// to send, if no message arrives before.
        pub fn poll_timeout(&self) -> Option<Millis> {
            if self.cancel_pending {
                return Some(0);
            }
            match self.phase {
                Phase::Finished => None,
                Phase::Begin => Some(self.control.due_at(&self.control_rtt)),
                Phase::Commit => Some(self.commit_due()),
                Phase::Chunks if self.all_sent() => Some(self.commit_due()),
                Phase::Chunks => self
                    .chunks
                    .iter()
                    .filter(|c| !c.acked && c.pending.attempts > 0)
                    .map(|c| self.chunk_due(c))
                    .min(),
            }
        }

        /// Handles a robot message (others than mission transfer are ignored).
        pub fn on_message(&mut self, now: Millis, message: &RobotMessage) {
            match *message {
                RobotMessage::MissionBeginAck {
                    mission_id,
                    refusal,
                } if mission_id == self.mission_id && self.phase == Phase::Begin => {
                    self.control.answered(now, &mut self.control_rtt);
                    self.control = Pending::default();
                    match refusal {
                        Some(refusal) => self.fail(UploadError::Refused(refusal)),
                        None => {
                            self.phase = Phase::Chunks;
                            self.last_progress = now;
                        }
                    }
                }
                RobotMessage::MissionChunkAck {
                    mission_id,
                    next_missing,
                    received,
                } if mission_id == self.mission_id && self.phase == Phase::Chunks => {
                    self.on_chunk_ack(now, usize::from(next_missing), received, true);
                }
                RobotMessage::MissionCommitAck {
                    mission_id,
                    refusal,
                } if mission_id == self.mission_id
                    && matches!(self.phase, Phase::Chunks | Phase::Commit)
                    && self.control.attempts > 0 =>
                {
                    if !self.commit_behind_chunks {
                        self.control.answered(now, &mut self.control_rtt);
                    }
                    match refusal {
                        None => {
                            self.phase = Phase::Finished;
                            self.status = UploadStatus::Completed {
                                mission_id,
                                elapsed_ms: now.saturating_sub(self.started_at),
                            };
                        }
                        // A missing chunk the mission does not have would leave nothing to
                        // resend and the upload waiting for ever: that refusal fails it.
                        Some(MissionRefusal::Incomplete {
                            first_missing_chunk,
                        }) if usize::from(first_missing_chunk) < self.chunks.len() => {
                            self.on_incomplete(now, usize::from(first_missing_chunk));
                        }
                        Some(refusal) => self.fail(UploadError::Refused(refusal)),
                    }
                }
                _ => {}
            }
        }

        /// A commit refused as incomplete at chunk `missing`: the robot holds every chunk
        /// before it, and lacks it (lost, if it was sent before the commit; when it was
        /// acknowledged, the robot has lost it since, and it is sent afresh).
        fn on_incomplete(&mut self, now: Millis, missing: usize) {
            let commit_floor = self.commit_floor;
            self.control = Pending::default();
            self.commit_behind_chunks = false;
            self.phase = Phase::Chunks;
            self.last_progress = now;
            let chunk = &mut self.chunks[missing];
            if chunk.acked {
                *chunk = ChunkState::default();
            } else if chunk.pending.attempts > 0 && chunk.order < commit_floor {
                chunk.lost = true;
            }
            self.on_chunk_ack(now, missing, 0, false);
        }

        /// An acknowledgement: every chunk below `next_missing` and those of the `received`
        /// bitmap (bit b: chunk next_missing + 1 + b) have arrived. `timed` if it answers a
        /// chunk, so that the round trips of chunks sent once are measured.
        fn on_chunk_ack(&mut self, now: Millis, next_missing: usize, received: u32, timed: bool) {
            let total = self.chunks.len();
            let selective = (0..32usize)
                .filter(|bit| received & (1 << bit) != 0)
                .map(|bit| next_missing + 1 + bit);
            let mut progress = false;
            for index in (0..next_missing.min(total)).chain(selective.filter(|&i| i < total)) {
                let chunk = &mut self.chunks[index];
                if chunk.acked || chunk.pending.attempts == 0 {
                    continue;
                }
                chunk.acked = true;
                progress = true;
                // Of the transmissions that may have arrived, the earliest.
                self.highest_acked_order = self.highest_acked_order.max(chunk.floor);
                if !timed {
                    continue;
                }
                if let Some(rtt) = chunk.pending.answered(now, &mut self.chunk_rtt) {
                    self.min_chunk_rtt_ms = Some(self.min_chunk_rtt_ms.map_or(rtt, |m| m.min(rtt)));
                }
            }
            if timed {
                self.reported_until = self.reported_until.max(next_missing + 33);
            }
            if progress {
                self.last_progress = now;
            }
            let count = self.points.len();
            let acked = (0..total)
                .filter(|&i| self.chunks[i].acked)
                .map(|i| CHUNK_POINTS.min(count - i * CHUNK_POINTS))
                .sum();
            self.status = UploadStatus::Uploading {
                mission_id: self.mission_id,
                acked,
                total: count,
            };
            if acked == count {
                // A commit already sent (behind the last chunks) keeps its timer.
                self.phase = Phase::Commit;
                // With no round trip of a small frame measured (the begin was resent, and
                // no heartbeat came in), time the commit by the shortest chunk round trip:
                // a larger frame on the same link, so no shorter than the commit's.
                if let (None, Some(rtt)) = (self.control_rtt.srtt_ms(), self.min_chunk_rtt_ms) {
                    self.control_rtt.sample(rtt);
                }
            }
        }
    }
}

#[cfg(test)]
mod receiver_tests {
    use super::*;

    type Receiver = MissionReceiver<64>;

    fn points(count: usize) -> heapless::Vec<Point, 64> {
        (0..count)
            .map(|i| Point {
                x: i as f32,
                y: -(i as f32),
            })
            .collect()
    }

    fn begin(receiver: &mut Receiver, now: Millis, id: u32, count: u16, busy: bool) -> Received {
        let message = GroundMessage::MissionBegin {
            mission_id: id,
            count,
            crc: mission_crc(&points(usize::from(count))),
        };
        receiver.on_message(now, &message, busy)
    }

    fn begin_ack(id: u32, refusal: Option<MissionRefusal>) -> Received {
        Received::reply(RobotMessage::MissionBeginAck {
            mission_id: id,
            refusal,
        })
    }

    fn chunk(
        receiver: &mut Receiver,
        now: Millis,
        id: u32,
        chunk: u16,
        part: &[Point],
    ) -> Received {
        let message = GroundMessage::MissionChunk {
            mission_id: id,
            chunk,
            points: heapless::Vec::from_slice(part).unwrap(),
        };
        receiver.on_message(now, &message, false)
    }

    fn chunk_ack(id: u32, next_missing: u16, received: u32) -> Received {
        Received::reply(RobotMessage::MissionChunkAck {
            mission_id: id,
            next_missing,
            received,
        })
    }

    /// Sends every chunk of `count` points of mission `id`.
    fn send_all(receiver: &mut Receiver, id: u32, count: usize) {
        for (index, part) in points(count).chunks(CHUNK_POINTS).enumerate() {
            chunk(receiver, 0, id, index as u16, part);
        }
    }

    fn commit(receiver: &mut Receiver, id: u32, busy: bool) -> Received {
        receiver.on_message(0, &GroundMessage::MissionCommit { mission_id: id }, busy)
    }

    fn commit_ack(id: u32, refusal: Option<MissionRefusal>, switched: bool) -> Received {
        Received {
            reply: Some(RobotMessage::MissionCommitAck {
                mission_id: id,
                refusal,
            }),
            switched,
        }
    }

    /// A receiver holding mission 1 of 30 points (two chunks).
    fn holding_one() -> Receiver {
        let mut receiver = Receiver::new(64, 1000);
        assert_eq!(begin(&mut receiver, 0, 1, 30, false), begin_ack(1, None));
        send_all(&mut receiver, 1, 30);
        assert_eq!(commit(&mut receiver, 1, false), commit_ack(1, None, true));
        receiver
    }

    #[test]
    fn chunks_are_tracked_past_the_first_bitmap_word() {
        let mut set = ChunkSet::EMPTY;
        for chunk in [0, 31, 32, 33, 70, 2730] {
            assert!(!set.contains(chunk));
            set.insert(chunk);
            assert!(set.contains(chunk));
        }
        for chunk in [1, 30, 34, 64, 69, 71, 2729] {
            assert!(!set.contains(chunk), "chunk {chunk}");
        }
        assert_eq!(set.first_missing(1), 1);
        assert_eq!(set.first_missing(5), 1);
        set.insert(1);
        assert_eq!(set.first_missing(3), 2);
        assert_eq!(ChunkSet::EMPTY.first_missing(4), 0);
    }

    #[test]
    fn the_summary_describes_the_active_mission() {
        let mut receiver = holding_one();
        assert_eq!(receiver.mission_id(), 1);
        assert_eq!(receiver.mission(), &points(30)[..]);
        assert_eq!(
            receiver.summary(MissionState::Ready),
            MissionSummary {
                mission_id: 1,
                count: 30,
                crc: mission_crc(&points(30)),
                state: MissionState::Ready,
            }
        );
        receiver.clear();
        assert_eq!(receiver.mission_id(), 0);
        assert!(receiver.mission().is_empty());
        assert_eq!(
            receiver.summary(MissionState::Empty),
            MissionSummary {
                mission_id: 0,
                count: 0,
                crc: 0,
                state: MissionState::Empty,
            }
        );
    }

    #[test]
    fn a_mission_may_hold_exactly_the_capacity_and_no_fewer_than_two_points() {
        let mut receiver = Receiver::new(40, 1000);
        assert_eq!(receiver.capacity(), 40);
        assert_eq!(begin(&mut receiver, 0, 3, 40, false), begin_ack(3, None));
        assert_eq!(
            begin(&mut receiver, 0, 4, 41, false),
            begin_ack(4, Some(MissionRefusal::OverCapacity { capacity: 40 }))
        );
        assert_eq!(begin(&mut receiver, 0, 5, 2, false), begin_ack(5, None));
        assert_eq!(
            begin(&mut receiver, 0, 6, 1, false),
            begin_ack(6, Some(MissionRefusal::TooFew))
        );
        assert_eq!(
            begin(&mut receiver, 0, 0, 10, false),
            begin_ack(0, Some(MissionRefusal::UnknownMission))
        );
        send_all(&mut receiver, 5, 2);
        assert_eq!(commit(&mut receiver, 5, false), commit_ack(5, None, true));
    }

    #[test]
    fn begin_commit_and_chunks_of_the_active_mission_are_answered_again_even_while_busy() {
        let mut receiver = holding_one();
        assert_eq!(begin(&mut receiver, 0, 1, 30, true), begin_ack(1, None));
        // Every chunk of the active mission is acknowledged.
        assert_eq!(
            chunk(&mut receiver, 0, 1, 0, &points(24)),
            chunk_ack(1, 2, 0)
        );
        assert_eq!(commit(&mut receiver, 1, true), commit_ack(1, None, false));
        // Mission 0 is never active.
        assert_eq!(
            commit(&mut receiver, 0, false),
            commit_ack(0, Some(MissionRefusal::UnknownMission), false)
        );
        let ignored = Received {
            reply: None,
            switched: false,
        };
        assert_eq!(chunk(&mut receiver, 0, 0, 0, &points(24)), ignored);
        assert_eq!(receiver.mission_id(), 1);
    }

    #[test]
    fn a_repeated_begin_keeps_the_staged_chunks_and_the_upload_alive() {
        let mut receiver = holding_one();
        let part = points(50);
        assert_eq!(begin(&mut receiver, 0, 2, 50, false), begin_ack(2, None));
        chunk(&mut receiver, 0, 2, 0, &part[..24]);
        // Repeated while the robot drives mission 1: still accepted, nothing lost.
        assert_eq!(begin(&mut receiver, 900, 2, 50, true), begin_ack(2, None));
        receiver.poll(1900);
        assert_eq!(
            chunk(&mut receiver, 1900, 2, 2, &part[48..]),
            chunk_ack(2, 1, 0b1)
        );
        receiver.poll(2900);
        assert_eq!(
            chunk(&mut receiver, 2900, 2, 1, &part[24..48]),
            chunk_ack(2, 3, 0)
        );
        // A commit while busy is refused but the upload stays staged.
        assert_eq!(
            commit(&mut receiver, 2, true),
            commit_ack(2, Some(MissionRefusal::Busy), false)
        );
        assert_eq!(commit(&mut receiver, 2, false), commit_ack(2, None, true));
        assert_eq!(receiver.mission(), &part[..]);
    }

    #[test]
    fn a_commit_refused_as_incomplete_keeps_the_upload_alive() {
        let mut receiver = holding_one();
        begin(&mut receiver, 100, 2, 30, false);
        let all = points(30);
        chunk(&mut receiver, 200, 2, 0, &all[..CHUNK_POINTS]);
        let commit_at = |receiver: &mut Receiver, now| {
            receiver.on_message(now, &GroundMessage::MissionCommit { mission_id: 2 }, false)
        };
        let incomplete = MissionRefusal::Incomplete {
            first_missing_chunk: 1,
        };
        assert_eq!(
            commit_at(&mut receiver, 1100),
            commit_ack(2, Some(incomplete), false)
        );
        // 1 s after the commit, not after the last chunk: still staged.
        receiver.poll(2100);
        chunk(&mut receiver, 2100, 2, 1, &all[CHUNK_POINTS..]);
        assert_eq!(commit_at(&mut receiver, 2100), commit_ack(2, None, true));
        assert_eq!(receiver.mission_id(), 2);
    }

    #[test]
    fn a_quiet_upload_is_dropped_only_after_the_whole_timeout() {
        let mut receiver = holding_one();
        begin(&mut receiver, 100, 2, 30, false);
        receiver.poll(1100);
        send_all(&mut receiver, 2, 30);
        assert_eq!(commit(&mut receiver, 2, false), commit_ack(2, None, true));

        begin(&mut receiver, 2000, 3, 30, false);
        receiver.poll(3001);
        send_all(&mut receiver, 3, 30);
        assert_eq!(
            commit(&mut receiver, 3, false),
            commit_ack(3, Some(MissionRefusal::UnknownMission), false)
        );
        assert_eq!(receiver.mission_id(), 2);
    }

    #[test]
    fn chunks_of_the_wrong_length_or_beyond_the_mission_are_ignored() {
        let mut receiver = holding_one();
        let part = points(30);
        begin(&mut receiver, 0, 2, 30, false);
        // The last chunk must carry exactly the remaining 6 points.
        assert_eq!(
            chunk(&mut receiver, 0, 2, 1, &part[24..29]),
            chunk_ack(2, 0, 0)
        );
        assert_eq!(
            chunk(&mut receiver, 0, 2, 0, &part[..23]),
            chunk_ack(2, 0, 0)
        );
        assert_eq!(chunk(&mut receiver, 0, 2, 2, &[]), chunk_ack(2, 0, 0));
        assert_eq!(
            chunk(&mut receiver, 0, 2, 3, &part[..6]),
            chunk_ack(2, 0, 0)
        );
        assert_eq!(
            chunk(&mut receiver, 0, 2, 1, &part[24..]),
            chunk_ack(2, 0, 0b1)
        );
        assert_eq!(
            commit(&mut receiver, 2, false),
            commit_ack(
                2,
                Some(MissionRefusal::Incomplete {
                    first_missing_chunk: 0
                }),
                false
            )
        );
        assert_eq!(
            chunk(&mut receiver, 0, 2, 0, &part[..24]),
            chunk_ack(2, 2, 0)
        );
        assert_eq!(commit(&mut receiver, 2, false), commit_ack(2, None, true));
        assert_eq!(receiver.mission(), &part[..]);
    }

    #[test]
    fn the_selective_ack_covers_the_32_chunks_after_the_first_missing_one() {
        let mut receiver = MissionReceiver::<1000>::new(1000, 1000);
        let count = 40 * CHUNK_POINTS;
        let all: heapless::Vec<Point, 1000> = (0..count)
            .map(|i| Point {
                x: i as f32,
                y: 0.0,
            })
            .collect();
        let message = GroundMessage::MissionBegin {
            mission_id: 7,
            count: count as u16,
            crc: mission_crc(&all),
        };
        receiver.on_message(0, &message, false);
        let mut last = None;
        // Chunk 0 and every odd chunk from 3 up.
        for index in core::iter::once(0).chain((3..40).step_by(2)) {
            let message = GroundMessage::MissionChunk {
                mission_id: 7,
                chunk: index,
                points: heapless::Vec::from_slice(
                    &all[usize::from(index) * CHUNK_POINTS..][..CHUNK_POINTS],
                )
                .unwrap(),
            };
            last = receiver.on_message(0, &message, false).reply;
        }
        // Missing: 1. Bit i stands for chunk 2 + i: chunks 3, 5, ... 33 are bits 1, 3, ... 31.
        assert_eq!(
            last,
            Some(RobotMessage::MissionChunkAck {
                mission_id: 7,
                next_missing: 1,
                received: 0xaaaa_aaaa,
            })
        );
    }

    #[test]
    fn only_the_named_upload_is_cancelled_or_committed() {
        let mut receiver = holding_one();
        begin(&mut receiver, 0, 2, 30, false);
        send_all(&mut receiver, 2, 30);
        let cancel_other = GroundMessage::MissionCancel { mission_id: 3 };
        assert_eq!(
            receiver.on_message(0, &cancel_other, false),
            Received {
                reply: None,
                switched: false
            }
        );
        assert_eq!(
            commit(&mut receiver, 3, false),
            commit_ack(3, Some(MissionRefusal::UnknownMission), false)
        );
        assert_eq!(commit(&mut receiver, 2, false), commit_ack(2, None, true));
    }

    #[test]
    fn an_infinite_x_is_refused_with_its_index() {
        let mut receiver = holding_one();
        let mut part = points(30);
        part[12].x = f32::INFINITY;
        let message = GroundMessage::MissionBegin {
            mission_id: 2,
            count: 30,
            crc: mission_crc(&part),
        };
        receiver.on_message(0, &message, false);
        for (index, piece) in part.chunks(CHUNK_POINTS).enumerate() {
            chunk(&mut receiver, 0, 2, index as u16, piece);
        }
        assert_eq!(
            commit(&mut receiver, 2, false),
            commit_ack(2, Some(MissionRefusal::InvalidPoint { index: 12 }), false)
        );
        assert_eq!(receiver.mission_id(), 1);
    }
}

#[cfg(test)]
#[cfg(feature = "alloc")]
mod uploader_tests {
    extern crate std;

    use std::vec::Vec;

    use super::*;
    use crate::retry::RetryPolicy;

    fn points(count: usize) -> Vec<Point> {
        (0..count)
            .map(|i| Point {
                x: i as f32,
                y: 1.0,
            })
            .collect()
    }

    fn begin_ack(refusal: Option<MissionRefusal>) -> RobotMessage {
        RobotMessage::MissionBeginAck {
            mission_id: 1,
            refusal,
        }
    }

    fn chunk_ack(next_missing: u16, received: u32) -> RobotMessage {
        RobotMessage::MissionChunkAck {
            mission_id: 1,
            next_missing,
            received,
        }
    }

    fn commit_ack(refusal: Option<MissionRefusal>) -> RobotMessage {
        RobotMessage::MissionCommitAck {
            mission_id: 1,
            refusal,
        }
    }

    const COMMIT: Option<GroundMessage> = Some(GroundMessage::MissionCommit { mission_id: 1 });

    fn uploading(acked: usize, total: usize) -> UploadStatus {
        UploadStatus::Uploading {
            mission_id: 1,
            acked,
            total,
        }
    }

    /// An uploader of `count` points as mission 1, begin sent at 0 and acknowledged at `at`.
    fn in_chunks(config: UploadConfig, count: usize, at: Millis) -> MissionUploader {
        let mut uploader = MissionUploader::new(config);
        uploader.start(0, 1, points(count), 1024);
        assert!(matches!(
            uploader.poll_transmit(0),
            Some(GroundMessage::MissionBegin { .. })
        ));
        uploader.on_message(at, &begin_ack(None));
        uploader
    }

    /// What an uploader sent.
    #[derive(Debug, PartialEq)]
    enum Sent {
        Chunk(u16),
        Commit,
    }

    use Sent::{Chunk, Commit};

    /// The chunks and commits sent at `now`, the chunks' points checked.
    fn sent(uploader: &mut MissionUploader, now: Millis) -> Vec<Sent> {
        let all = uploader.points().to_vec();
        core::iter::from_fn(|| uploader.poll_transmit(now))
            .map(|message| match message {
                GroundMessage::MissionChunk {
                    mission_id: 1,
                    chunk,
                    points,
                } => {
                    let start = usize::from(chunk) * CHUNK_POINTS;
                    let end = (start + CHUNK_POINTS).min(all.len());
                    assert_eq!(&points[..], &all[start..end], "chunk {chunk}");
                    Chunk(chunk)
                }
                GroundMessage::MissionCommit { mission_id: 1 } => Commit,
                other => panic!("neither a chunk nor a commit: {other:?}"),
            })
            .collect()
    }

    /// Chunks `range` in order.
    fn chunks(range: core::ops::Range<u16>) -> Vec<Sent> {
        range.map(Chunk).collect()
    }

    /// Chunks `range` in order and the commit behind them.
    fn chunks_and_commit(range: core::ops::Range<u16>) -> Vec<Sent> {
        range.map(Chunk).chain([Commit]).collect()
    }

    fn two_attempts() -> UploadConfig {
        UploadConfig {
            retry: RetryPolicy {
                max_attempts: 2,
                ..RetryPolicy::default()
            },
            ..UploadConfig::default()
        }
    }

    fn incomplete(chunk: u16) -> RobotMessage {
        commit_ack(Some(MissionRefusal::Incomplete {
            first_missing_chunk: chunk,
        }))
    }

    #[test]
    fn an_upload_may_have_two_points_or_exactly_the_capacity() {
        let mut uploader = MissionUploader::new(UploadConfig::default());
        assert_eq!(uploader.status(), UploadStatus::Idle);
        assert_eq!(uploader.poll_timeout(), None);
        uploader.start(0, 1, points(2), 2);
        assert_eq!(uploader.status(), uploading(0, 2));
        assert_eq!(uploader.points(), &points(2)[..]);
        assert_eq!(uploader.crc(), mission_crc(&points(2)));
        assert_eq!(uploader.poll_timeout(), Some(0));
        assert_eq!(
            uploader.poll_transmit(0),
            Some(GroundMessage::MissionBegin {
                mission_id: 1,
                count: 2,
                crc: mission_crc(&points(2)),
            })
        );
        uploader.start(0, 1, points(50), 50);
        assert_eq!(uploader.status(), uploading(0, 50));
    }

    #[test]
    fn begin_is_resent_at_its_timeout_and_acks_of_other_missions_are_ignored() {
        let mut uploader = MissionUploader::new(UploadConfig::default());
        uploader.start(1000, 1, points(30), 1024);
        assert!(uploader.poll_transmit(1000).is_some());
        assert_eq!(uploader.poll_timeout(), Some(1250));
        let other = RobotMessage::MissionBeginAck {
            mission_id: 2,
            refusal: Some(MissionRefusal::Busy),
        };
        uploader.on_message(1100, &other);
        assert_eq!(uploader.status(), uploading(0, 30));
        assert_eq!(uploader.poll_transmit(1249), None);
        assert!(matches!(
            uploader.poll_transmit(1250),
            Some(GroundMessage::MissionBegin { mission_id: 1, .. })
        ));
        assert_eq!(uploader.retransmissions(), 1);
        // The answer to a resent begin is no round-trip sample.
        uploader.on_message(1300, &begin_ack(None));
        assert_eq!(uploader.srtt_ms(), None);
        assert_eq!(sent(&mut uploader, 1300), [Chunk(0), Chunk(1), Commit]);
    }

    #[test]
    fn the_commit_follows_the_last_chunk_and_its_answer_completes_the_upload() {
        let mut uploader = MissionUploader::new(UploadConfig::default());
        uploader.start(1000, 1, points(30), 1024);
        assert!(uploader.poll_transmit(1000).is_some());
        uploader.on_message(1010, &begin_ack(None));
        assert_eq!(uploader.srtt_ms(), Some(10.0));
        // The commit goes right behind the last chunk, with no round trip in between.
        assert_eq!(sent(&mut uploader, 1010), [Chunk(0), Chunk(1), Commit]);
        // Begin's 10 ms round trip: 10 + 4 × 5 = 30, raised to 50, from the last progress.
        assert_eq!(uploader.poll_timeout(), Some(1060));
        uploader.on_message(1030, &chunk_ack(1, 0));
        assert_eq!(uploader.status(), uploading(24, 30));
        assert_eq!(uploader.poll_timeout(), Some(1080));
        uploader.on_message(1040, &chunk_ack(2, 0));
        assert_eq!(uploader.status(), uploading(30, 30));
        // The commit on its way is not sent again.
        assert_eq!(uploader.poll_transmit(1040), None);
        assert_eq!(uploader.poll_timeout(), Some(1090));
        // Answers that belong to other stages or missions change nothing.
        uploader.on_message(1045, &chunk_ack(2, 0));
        uploader.on_message(1045, &begin_ack(Some(MissionRefusal::Busy)));
        let other = RobotMessage::MissionCommitAck {
            mission_id: 2,
            refusal: None,
        };
        uploader.on_message(1045, &other);
        assert_eq!(uploader.poll_transmit(1045), None);
        assert_eq!(uploader.status(), uploading(30, 30));
        assert_eq!(uploader.retransmissions(), 0);

        uploader.on_message(1050, &commit_ack(None));
        assert_eq!(
            uploader.status(),
            UploadStatus::Completed {
                mission_id: 1,
                elapsed_ms: 50
            }
        );
        // It waited behind the chunks: no sample of a small frame's round trip.
        assert_eq!(uploader.srtt_ms(), Some(10.0));
        assert_eq!(uploader.poll_transmit(1050), None);
        assert_eq!(uploader.poll_timeout(), None);
        // Nothing left to cancel.
        uploader.cancel();
        assert_eq!(uploader.poll_transmit(1060), None);
        assert!(matches!(uploader.status(), UploadStatus::Completed { .. }));
    }

    #[test]
    fn a_chunk_whose_acknowledgement_was_lost_is_not_resent() {
        let mut uploader = in_chunks(UploadConfig::default(), 5 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 5), chunks_and_commit(0..5));
        for (i, at) in [21, 41, 61, 81].into_iter().enumerate() {
            uploader.on_message(at, &chunk_ack(i as u16 + 1, 0));
            assert_eq!(sent(&mut uploader, at), []);
        }
        // The last chunk's acknowledgement is lost; the commit's answer says it arrived.
        uploader.on_message(101, &commit_ack(None));
        assert!(matches!(
            uploader.status(),
            UploadStatus::Completed { mission_id: 1, .. }
        ));
        assert_eq!(uploader.retransmissions(), 0);
    }

    #[test]
    fn at_the_tail_the_commit_asks_for_the_missing_chunk_instead_of_a_timer() {
        let mut uploader = in_chunks(UploadConfig::default(), 5 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 5), chunks_and_commit(0..5));
        for (i, at) in [21, 41, 61, 81].into_iter().enumerate() {
            uploader.on_message(at, &chunk_ack(i as u16 + 1, 0));
        }
        // No chunk timer at the tail: the commit's, from the last progress.
        assert_eq!(uploader.poll_timeout(), Some(81 + 50));
        // The last chunk was lost, before the commit: resent at once.
        uploader.on_message(82, &incomplete(4));
        assert_eq!(uploader.status(), uploading(96, 120));
        assert_eq!(sent(&mut uploader, 82), [Chunk(4)]);
        // Its acknowledgement will complete the upload: the next commit waits a timeout.
        assert_eq!(uploader.poll_timeout(), Some(82 + 50));
        uploader.on_message(100, &chunk_ack(5, 0));
        assert_eq!(sent(&mut uploader, 100), [Commit]);
        uploader.on_message(102, &commit_ack(None));
        assert!(matches!(
            uploader.status(),
            UploadStatus::Completed { mission_id: 1, .. }
        ));
        assert_eq!(uploader.retransmissions(), 2, "the chunk and the commit");
    }

    #[test]
    fn a_commit_refused_as_incomplete_before_its_chunk_was_resent_proves_nothing() {
        let mut uploader = in_chunks(UploadConfig::default(), 30, 5);
        assert_eq!(sent(&mut uploader, 5), [Chunk(0), Chunk(1), Commit]);
        // Chunk 0 overtaken by chunk 1: resent after the commit.
        uploader.on_message(20, &chunk_ack(0, 0b1));
        assert_eq!(sent(&mut uploader, 20), [Chunk(0)]);
        // The commit, sent before that resend, finds chunk 0 missing: no news.
        uploader.on_message(21, &incomplete(0));
        assert_eq!(sent(&mut uploader, 21), []);
        // Its answer is progress: the next commit waits a timeout from it.
        assert_eq!(uploader.poll_timeout(), Some(21 + 50));
        assert_eq!(sent(&mut uploader, 71), [Commit]);
        // This one was sent after the resend: chunk 0 is lost again.
        uploader.on_message(73, &incomplete(0));
        assert_eq!(sent(&mut uploader, 73), [Chunk(0)]);
        assert_eq!(uploader.retransmissions(), 3);
    }

    #[test]
    fn a_chunk_lost_after_it_was_acknowledged_is_sent_afresh() {
        let mut uploader = in_chunks(UploadConfig::default(), 30, 5);
        assert_eq!(sent(&mut uploader, 5), [Chunk(0), Chunk(1), Commit]);
        uploader.on_message(10, &chunk_ack(2, 0));
        assert_eq!(uploader.poll_transmit(10), None);
        // The robot lost chunk 1 since (its staging was dropped and begun again).
        uploader.on_message(12, &incomplete(1));
        assert_eq!(uploader.status(), uploading(24, 30));
        assert_eq!(sent(&mut uploader, 12), [Chunk(1)]);
        uploader.on_message(14, &chunk_ack(2, 0));
        assert_eq!(uploader.poll_transmit(14), COMMIT);
        let mismatch = MissionRefusal::CrcMismatch { actual: 5 };
        uploader.on_message(16, &commit_ack(Some(mismatch)));
        assert_eq!(
            uploader.status(),
            UploadStatus::Failed {
                mission_id: 1,
                error: UploadError::Refused(mismatch)
            }
        );
    }

    #[test]
    fn answers_to_a_commit_not_sent_are_ignored_while_chunks_flow() {
        let mut uploader = in_chunks(UploadConfig::default(), 12 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 5), chunks(0..8));
        uploader.on_message(6, &begin_ack(Some(MissionRefusal::Busy)));
        uploader.on_message(6, &commit_ack(None));
        uploader.on_message(6, &incomplete(0));
        assert_eq!(uploader.status(), uploading(0, 288));
        assert_eq!(sent(&mut uploader, 6), []);
    }

    #[test]
    fn a_commit_refused_for_a_chunk_the_mission_lacks_fails_the_upload() {
        let mut uploader = in_chunks(UploadConfig::default(), 30, 5);
        assert_eq!(sent(&mut uploader, 5), [Chunk(0), Chunk(1), Commit]);
        uploader.on_message(10, &chunk_ack(2, 0));
        let beyond = MissionRefusal::Incomplete {
            first_missing_chunk: 2,
        };
        uploader.on_message(12, &commit_ack(Some(beyond)));
        assert_eq!(
            uploader.status(),
            UploadStatus::Failed {
                mission_id: 1,
                error: UploadError::Refused(beyond)
            }
        );
    }

    #[test]
    fn an_unanswered_commit_times_out_as_the_commit_stage() {
        let mut uploader = in_chunks(two_attempts(), 30, 5);
        assert_eq!(sent(&mut uploader, 5), [Chunk(0), Chunk(1), Commit]);
        uploader.on_message(10, &chunk_ack(2, 0));
        // Begin's 5 ms round trip gives the 50 ms floor, from the last progress, doubled for
        // the second attempt.
        assert_eq!(uploader.poll_transmit(59), None);
        assert_eq!(uploader.poll_transmit(60), COMMIT);
        assert_eq!(uploader.poll_transmit(159), None);
        assert_eq!(
            uploader.status(),
            uploading(30, 30),
            "not given up before the last timeout"
        );
        assert_eq!(uploader.poll_transmit(160), None);
        assert_eq!(
            uploader.status(),
            UploadStatus::Failed {
                mission_id: 1,
                error: UploadError::Timeout {
                    stage: "commit",
                    attempts: 2
                }
            }
        );
        assert_eq!(uploader.retransmissions(), 1);
    }

    #[test]
    fn at_the_tail_only_the_commit_is_resent_while_nothing_answers() {
        let mut uploader = in_chunks(two_attempts(), 30, 5);
        assert_eq!(sent(&mut uploader, 5), [Chunk(0), Chunk(1), Commit]);
        assert_eq!(uploader.poll_timeout(), Some(55));
        assert_eq!(sent(&mut uploader, 55), [Commit]);
        assert_eq!(uploader.poll_timeout(), Some(155));
        assert_eq!(sent(&mut uploader, 155), []);
        assert_eq!(
            uploader.status(),
            UploadStatus::Failed {
                mission_id: 1,
                error: UploadError::Timeout {
                    stage: "commit",
                    attempts: 2
                }
            }
        );
    }

    #[test]
    fn with_no_small_frame_measured_the_commit_is_timed_by_the_shortest_chunk_round_trip() {
        let mut uploader = MissionUploader::new(UploadConfig::default());
        uploader.start(0, 1, points(30), 1024);
        assert!(uploader.poll_transmit(0).is_some());
        assert!(uploader.poll_transmit(250).is_some());
        uploader.on_message(260, &begin_ack(None));
        assert_eq!(uploader.srtt_ms(), None);
        assert_eq!(sent(&mut uploader, 260), [Chunk(0), Chunk(1), Commit]);
        assert_eq!(uploader.poll_timeout(), Some(260 + 250));
        // Round trips of 20 and 40 ms: the shortest, 20 + 4 × 10, times the commit.
        uploader.on_message(280, &chunk_ack(1, 0));
        uploader.on_message(300, &chunk_ack(2, 0));
        assert_eq!(uploader.srtt_ms(), Some(20.0));
        assert_eq!(uploader.poll_timeout(), Some(300 + 60));
    }

    #[test]
    fn a_chunk_overtaken_by_one_acknowledged_chunk_is_resent_once_per_round_trip() {
        let mut uploader = in_chunks(UploadConfig::default(), 5 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 10), chunks_and_commit(0..5));
        // Chunk 1, sent after chunk 0, arrived: on a link that keeps the order, 0 is lost.
        uploader.on_message(20, &chunk_ack(0, 0b1));
        assert_eq!(uploader.status(), uploading(24, 120));
        assert_eq!(sent(&mut uploader, 20), [Chunk(0)]);
        assert_eq!(uploader.retransmissions(), 1);
        // Chunks sent before that resend say nothing of it: not resent again.
        uploader.on_message(21, &chunk_ack(0, 0b11));
        uploader.on_message(22, &chunk_ack(0, 0b1111));
        assert_eq!(sent(&mut uploader, 22), []);
        uploader.on_message(40, &chunk_ack(5, 0));
        assert_eq!(uploader.status(), uploading(120, 120));
        // The commit sent behind chunk 4 is on its way.
        assert_eq!(sent(&mut uploader, 40), []);
        assert_eq!(uploader.retransmissions(), 1);
    }

    #[test]
    fn every_chunk_an_acknowledgement_shows_missing_is_resent_at_once() {
        let mut uploader = in_chunks(UploadConfig::default(), 6 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 10), chunks_and_commit(0..6));
        // Chunks 2, 3 and 5 arrived; 0, 1 and 4, sent before chunk 5, are lost.
        uploader.on_message(20, &chunk_ack(0, 0b10110));
        assert_eq!(sent(&mut uploader, 20), [Chunk(0), Chunk(1), Chunk(4)]);
        assert_eq!(uploader.retransmissions(), 3);
    }

    #[test]
    fn a_chunk_an_acknowledgement_cannot_report_is_not_taken_for_lost() {
        let config = UploadConfig {
            window: 40,
            ..UploadConfig::default()
        };
        let mut uploader = in_chunks(config, 40 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 10), chunks_and_commit(0..40));
        // Chunks 1 to 32 arrived but 5; 0 and 5 are resent. Chunks 33 to 39 lie beyond
        // the bitmap.
        uploader.on_message(20, &chunk_ack(0, !(1 << 4)));
        assert_eq!(sent(&mut uploader, 20), [Chunk(0), Chunk(5)]);
        // Chunk 5's resend arrived, 0's did not: 0 is resent. Chunks 33 to 39 were sent
        // before chunk 5's resend too, but the acknowledgement could not say they are missing.
        uploader.on_message(30, &chunk_ack(0, u32::MAX));
        assert_eq!(sent(&mut uploader, 30), [Chunk(0)]);
    }

    #[test]
    fn a_resend_on_timeout_is_no_proof_of_loss_for_the_chunks_sent_before_it() {
        let mut uploader = in_chunks(UploadConfig::default(), 12 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 5), chunks(0..8));
        assert_eq!(uploader.poll_timeout(), Some(255));
        assert_eq!(sent(&mut uploader, 255), [Chunk(0)]);
        // Chunk 0 acknowledged: its first transmission may be the one that arrived, so the
        // chunks sent after it are not proven lost.
        uploader.on_message(260, &chunk_ack(1, 0));
        assert_eq!(sent(&mut uploader, 260), [Chunk(8)]);
        assert_eq!(uploader.retransmissions(), 1);
    }

    #[test]
    fn a_lost_chunk_is_resent_once_per_expiry_and_the_upload_fails_after_the_last_attempt() {
        // A window of 2 keeps chunks unsent: timers, not the commit, find the losses.
        let config = UploadConfig {
            window: 2,
            ..two_attempts()
        };
        let mut uploader = in_chunks(config, 12 * CHUNK_POINTS, 10);
        assert_eq!(sent(&mut uploader, 10), [Chunk(0), Chunk(1)]);
        assert_eq!(uploader.poll_timeout(), Some(260));
        assert_eq!(sent(&mut uploader, 259), []);
        assert_eq!(sent(&mut uploader, 260), [Chunk(0)]);
        // Chunk 1's timer restarts at that resend; chunk 0 waits twice as long.
        assert_eq!(uploader.poll_timeout(), Some(510));
        assert_eq!(sent(&mut uploader, 509), []);
        assert_eq!(sent(&mut uploader, 510), [Chunk(1)]);
        assert_eq!(uploader.retransmissions(), 2);
        assert_eq!(uploader.poll_timeout(), Some(1010));
        assert_eq!(sent(&mut uploader, 1009), []);
        assert_eq!(uploader.status(), uploading(0, 288));
        assert_eq!(sent(&mut uploader, 1010), []);
        assert_eq!(
            uploader.status(),
            UploadStatus::Failed {
                mission_id: 1,
                error: UploadError::Timeout {
                    stage: "chunk",
                    attempts: 2
                }
            }
        );
    }

    #[test]
    fn the_window_refills_as_chunks_are_acknowledged() {
        let mut uploader = in_chunks(UploadConfig::default(), 12 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 5), chunks(0..8));
        uploader.on_message(30, &chunk_ack(1, 0));
        assert_eq!(sent(&mut uploader, 30), [Chunk(8)]);
        uploader.on_message(31, &chunk_ack(3, 0));
        assert_eq!(sent(&mut uploader, 31), [Chunk(9), Chunk(10)]);
        assert_eq!(uploader.status(), uploading(72, 288));
        // Chunk 11 is still to be sent, so chunk timers run: round trips 25, 26, 26 give
        // 25.23 + 4 × 7.44 = 54 ms from the last progress.
        assert_eq!(uploader.poll_timeout(), Some(31 + 54));
    }

    #[test]
    fn a_chunk_at_its_last_attempt_is_not_resent_when_overtaken_and_fails_when_refused() {
        let mut uploader = in_chunks(two_attempts(), 12 * CHUNK_POINTS, 5);
        assert_eq!(sent(&mut uploader, 10), chunks(0..8));
        uploader.on_message(20, &chunk_ack(0, 0b111));
        assert_eq!(
            sent(&mut uploader, 20),
            [Chunk(0), Chunk(8), Chunk(9), Chunk(10)]
        );
        // Chunks 1 to 10 arrived, some sent after chunk 0's second transmission: overtaken
        // again, but that was its last attempt.
        uploader.on_message(22, &chunk_ack(0, 0x3ff));
        assert_eq!(sent(&mut uploader, 22), [Chunk(11), Commit]);
        assert_eq!(uploader.retransmissions(), 1);
        assert!(matches!(uploader.status(), UploadStatus::Uploading { .. }));
        // The commit finds it missing: nothing left to send.
        uploader.on_message(24, &incomplete(0));
        assert_eq!(sent(&mut uploader, 24), []);
        assert_eq!(
            uploader.status(),
            UploadStatus::Failed {
                mission_id: 1,
                error: UploadError::Timeout {
                    stage: "chunk",
                    attempts: 2
                }
            }
        );
    }

    #[test]
    fn acks_of_chunks_never_sent_or_beyond_the_mission_count_nothing() {
        let mut uploader = in_chunks(UploadConfig::default(), 30, 5);
        assert_eq!(uploader.poll_timeout(), None);
        uploader.on_message(6, &chunk_ack(2, u32::MAX));
        assert_eq!(uploader.status(), uploading(0, 30));
        assert_eq!(sent(&mut uploader, 6), [Chunk(0), Chunk(1), Commit]);
        uploader.on_message(8, &chunk_ack(0, u32::MAX));
        assert_eq!(uploader.status(), uploading(6, 30));
        uploader.on_message(9, &chunk_ack(1, 0));
        assert_eq!(uploader.status(), uploading(30, 30));
        assert_eq!(uploader.poll_timeout(), Some(9 + 50));
    }

    #[test]
    fn a_cancel_is_sent_before_anything_else() {
        let mut uploader = in_chunks(UploadConfig::default(), 30, 5);
        uploader.cancel();
        assert_eq!(uploader.poll_timeout(), Some(0));
        assert_eq!(
            uploader.poll_transmit(6),
            Some(GroundMessage::MissionCancel { mission_id: 1 })
        );
        assert_eq!(uploader.poll_transmit(6), None);
        assert_eq!(uploader.poll_timeout(), None);
    }
}
