//! Mission transfer: the ground's [`MissionUploader`] and the robot's [`MissionReceiver`].
//!
//! ```text
//! ground                                   robot
//!   MissionBegin{id, count, crc}  ───────▶  stage (previous mission stays active)
//!                                 ◀───────  MissionBeginAck{id, refusal}
//!   MissionChunk{id, k, points}   ───────▶  (up to `window` chunks in flight)
//!                                 ◀───────  MissionChunkAck{id, next_missing, received}
//!   … lost chunks are resent after an adaptive timeout or when a later chunk is acked …
//!   MissionCommit{id}             ───────▶  verify count + CRC-32, switch in one step
//!                                 ◀───────  MissionCommitAck{id, refusal}
//! ```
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
                let result = self.commit(mission_id, busy);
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

    /// `Ok(true)` when a new mission was switched in, `Ok(false)` when it already was.
    fn commit(&mut self, id: u32, busy: bool) -> Result<bool, MissionRefusal> {
        if id != 0 && id == self.active_id {
            return Ok(false);
        }
        if id == 0 || id != self.staging_id {
            return Err(MissionRefusal::UnknownMission);
        }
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
        /// waiting for its timeout (as TCP's duplicate-ack threshold).
        pub fast_resend_after: u8,
    }

    impl Default for UploadConfig {
        /// 8 chunks in flight, fast resend after 3, the default [`RetryPolicy`].
        fn default() -> Self {
            Self {
                retry: RetryPolicy::default(),
                window: 8,
                fast_resend_after: 3,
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
        highest_acked_order: u32,
        last_progress: Millis,
        /// Time of the latest acknowledgement that acknowledged a chunk.
        last_chunk_ack: Option<Millis>,
        /// Smoothed interval between chunk acknowledgements while chunks flow, ms: the wire
        /// time of a chunk on a paced link.
        ack_gap_ms: Option<f32>,
        /// Shortest chunk round trip measured, ms: a chunk on an empty wire.
        min_chunk_rtt_ms: Option<u64>,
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
                last_progress: 0,
                last_chunk_ack: None,
                ack_gap_ms: None,
                min_chunk_rtt_ms: None,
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
            self.last_progress = now;
            self.last_chunk_ack = None;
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
                Phase::Begin | Phase::Commit => {
                    let stage = if self.phase == Phase::Begin {
                        "begin"
                    } else {
                        "commit"
                    };
                    if self.control.exhausted(now, &self.control_rtt) {
                        self.fail(UploadError::Timeout {
                            stage,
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
                    Some(if self.phase == Phase::Begin {
                        GroundMessage::MissionBegin {
                            mission_id: self.mission_id,
                            count: self.points.len() as u16,
                            crc: self.crc,
                        }
                    } else {
                        GroundMessage::MissionCommit {
                            mission_id: self.mission_id,
                        }
                    })
                }
                Phase::Chunks => self.poll_chunk(now),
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
                let due = self.chunk_due(chunk, tail);
                if chunk.pending.attempts >= self.config.retry.max_attempts && now >= due {
                    let attempts = chunk.pending.attempts;
                    self.fail(UploadError::Timeout {
                        stage: "chunk",
                        attempts,
                    });
                    return None;
                }
                let overtaken = self.highest_acked_order
                    >= chunk.order + u32::from(self.config.fast_resend_after);
                let timed_out = now >= due;
                if resend.is_none()
                    && (timed_out || overtaken)
                    && chunk.pending.attempts < self.config.retry.max_attempts
                {
                    resend = Some((index, timed_out));
                }
            }
            let index = match (resend, fresh) {
                (Some((index, timed_out)), _) => {
                    self.retransmissions += 1;
                    if timed_out {
                        // One resend per expiry, as TCP: the others' timers restart from now.
                        self.last_progress = now;
                    }
                    index
                }
                (None, Some(index)) if in_flight < usize::from(self.config.window) => index,
                _ => return None,
            };
            self.transmissions += 1;
            let chunk = &mut self.chunks[index];
            chunk.pending.sent(now);
            chunk.order = self.transmissions;
            let start = index * CHUNK_POINTS;
            let end = (start + CHUNK_POINTS).min(self.points.len());
            let points = heapless::Vec::from_slice(&self.points[start..end]).ok()?;
            Some(GroundMessage::MissionChunk {
                mission_id: self.mission_id,
                chunk: index as u16,
                points,
            })
        }

        /// True once every chunk has been sent at least once: the tail of the transfer.
        fn all_sent(&self) -> bool {
            self.chunks.iter().all(|c| c.pending.attempts > 0)
        }

        /// When an unacknowledged chunk counts as lost: its timeout runs from its latest
        /// transmission or from the latest acknowledgement that made progress, whichever is
        /// later (as TCP restarts its timer on every new ack), so chunks queued behind others
        /// on a slow wire are not resent while the transfer flows.
        fn chunk_due(&self, chunk: &ChunkState, tail: bool) -> Millis {
            let sent_at = chunk.pending.sent_at.unwrap_or(0);
            sent_at.max(self.last_progress) + self.chunk_timeout(chunk.pending.attempts, tail)
        }

        /// The chunk timeout for transmission number `attempt`. At the tail of the transfer
        /// no later chunk can reveal a loss, and the round trips measured while the window was
        /// full hold the queueing of up to `window` chunks, which the last ones no longer see:
        /// there the timeout is the round trip of a chunk on an empty wire plus two
        /// acknowledgement intervals (one chunk's wire time each on a paced link), at least the
        /// policy's shortest timeout, doubled on each retry and never longer than the regular
        /// timeout.
        fn chunk_timeout(&self, attempt: u8, tail: bool) -> u64 {
            let regular = self.chunk_rtt.timeout_ms(attempt);
            match (tail, self.min_chunk_rtt_ms, self.ack_gap_ms) {
                (true, Some(min_rtt), Some(gap)) => {
                    let base = (min_rtt + (2.0 * gap) as u64)
                        .max(u64::from(self.config.retry.min_timeout_ms));
                    (base << u32::from(attempt.saturating_sub(1)).min(16)).min(regular)
                }
                _ => regular,
            }
        }

        /// The next instant at which [`poll_transmit`](Self::poll_transmit) may have something
        /// to send, if no message arrives before.
        pub fn poll_timeout(&self) -> Option<Millis> {
            if self.cancel_pending {
                return Some(0);
            }
            match self.phase {
                Phase::Finished => None,
                Phase::Begin | Phase::Commit => Some(self.control.due_at(&self.control_rtt)),
                Phase::Chunks => {
                    let tail = self.all_sent();
                    self.chunks
                        .iter()
                        .filter(|c| !c.acked && c.pending.attempts > 0)
                        .map(|c| self.chunk_due(c, tail))
                        .min()
                }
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
                    self.on_chunk_ack(now, usize::from(next_missing), received);
                }
                RobotMessage::MissionCommitAck {
                    mission_id,
                    refusal,
                } if mission_id == self.mission_id && self.phase == Phase::Commit => {
                    self.control.answered(now, &mut self.control_rtt);
                    match refusal {
                        None => {
                            self.phase = Phase::Finished;
                            self.status = UploadStatus::Completed {
                                mission_id,
                                elapsed_ms: now.saturating_sub(self.started_at),
                            };
                        }
                        Some(MissionRefusal::Incomplete {
                            first_missing_chunk,
                        }) => {
                            if let Some(chunk) =
                                self.chunks.get_mut(usize::from(first_missing_chunk))
                            {
                                *chunk = ChunkState::default();
                            }
                            self.phase = Phase::Chunks;
                        }
                        Some(refusal) => self.fail(UploadError::Refused(refusal)),
                    }
                }
                _ => {}
            }
        }

        fn on_chunk_ack(&mut self, now: Millis, next_missing: usize, received: u32) {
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
                if let Some(rtt) = chunk.pending.answered(now, &mut self.chunk_rtt) {
                    // Only an unambiguous ack says which transmission got through.
                    self.highest_acked_order = self.highest_acked_order.max(chunk.order);
                    self.min_chunk_rtt_ms = Some(self.min_chunk_rtt_ms.map_or(rtt, |m| m.min(rtt)));
                }
            }
            if progress {
                if let Some(previous) = self.last_chunk_ack {
                    let gap = now.saturating_sub(previous) as f32;
                    self.ack_gap_ms =
                        Some(self.ack_gap_ms.map_or(gap, |g| 0.875 * g + 0.125 * gap));
                }
                self.last_chunk_ack = Some(now);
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
                self.phase = Phase::Commit;
                self.control = Pending::default();
            }
        }
    }
}
