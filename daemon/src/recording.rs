//! Run recordings in MCAP: pose samples, mission events and command outcomes, link statistics,
//! and the raw link bytes in both directions with their times (a tlog, but in MCAP). Poses use
//! Foxglove's well-known schemas (the channels of [`crate::topics`]), so Foxglove opens a
//! recording with no setup.
//!
//! The writer finishes a chunk every second, so a recording cut short by a crash stays
//! readable up to its last chunk; the run's end finishes and indexes the file.
//!
//! A recording is bounded ([`RecordingLimits`]): poses, raw bytes and other messages per
//! second of wall time, and its total size. What is over a limit is dropped and counted; the
//! first drop of each kind is said on `/events`, and the file's `waylink.limits` metadata
//! record and the run report's `recording_limited` say what was dropped.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::mission::StoredMission;
use crate::session::status::PoseView;
use crate::topics;
use mcap::records::MessageHeader;
use serde_json::Value;

/// Why a recording failed. The message names the file only by its name, not its path.
#[derive(Debug, thiserror::Error)]
#[error("recording {}: {message}", path.file_name().map(|f| f.to_string_lossy()).unwrap_or_default())]
pub struct RecordingError {
    /// The file.
    pub path: PathBuf,
    /// What failed.
    pub message: String,
}

/// What a recording keeps at most. The rates are token buckets holding [`BURST_S`] seconds
/// of their rate, so a burst after a stall (frames queued while the daemon was busy) is kept
/// while a sustained flood is cut to the rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordingLimits {
    /// Pose samples a second (the robot sends 200 at most; the rest of a flood is dropped).
    pub poses_per_s: u32,
    /// Raw link bytes a second, each direction (a 115200-baud link carries 11 520).
    pub raw_bytes_per_s: u64,
    /// Other messages (events, link statistics) a second.
    pub messages_per_s: u32,
    /// Size of the recording's messages in all; past it the recording is truncated (its
    /// track and metadata are still written at the end).
    pub total_bytes: u64,
}

impl Default for RecordingLimits {
    fn default() -> Self {
        Self {
            poses_per_s: 250,
            raw_bytes_per_s: 64 * 1024,
            messages_per_s: 100,
            total_bytes: 512 * 1024 * 1024,
        }
    }
}

/// Driven track points a recording keeps at most: past that every other point is dropped.
const MAX_TRACK_POINTS: usize = 20_000;

/// Bytes a message costs beyond its data (record header and index entry), roughly.
const MESSAGE_OVERHEAD: u64 = 40;

/// Seconds of its rate a limit's bucket holds.
pub const BURST_S: f64 = 2.0;

/// A token bucket: what may still be written, refilled at the limit's rate.
#[derive(Debug)]
struct Bucket {
    tokens: f64,
    last_ns: u64,
}

impl Bucket {
    fn full(rate: f64, now_ns: u64) -> Self {
        Self {
            tokens: rate * BURST_S,
            last_ns: now_ns,
        }
    }

    /// Takes `amount` if the bucket holds it, after refilling it at `rate` for the time since
    /// the last call.
    fn take(&mut self, now_ns: u64, rate: f64, amount: f64) -> bool {
        let elapsed = now_ns.saturating_sub(self.last_ns) as f64 / 1e9;
        self.last_ns = self.last_ns.max(now_ns);
        self.tokens = (self.tokens + elapsed * rate).min(rate * BURST_S);
        let within = self.tokens >= amount;
        if within {
            self.tokens -= amount;
        }
        within
    }
}

/// The buckets of the rate limits.
#[derive(Debug)]
struct Budget {
    poses: Bucket,
    rx: Bucket,
    tx: Bucket,
    messages: Bucket,
}

/// What was dropped.
#[derive(Debug, Default)]
struct Dropped {
    poses: u64,
    rx_bytes: u64,
    tx_bytes: u64,
    messages: u64,
    truncated: Option<u64>,
}

/// The kinds of message a limit applies to.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Pose,
    Rx,
    Tx,
    Message,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Pose => "poses",
            Kind::Rx => "received bytes",
            Kind::Tx => "sent bytes",
            Kind::Message => "other messages",
        }
    }
}

/// An MCAP recording being written.
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    last_flush_ns: u64,
    track: Vec<[f64; 2]>,
    track_every: usize,
    track_seen: usize,
    limits: RecordingLimits,
    budget: Budget,
    dropped: Dropped,
    written: u64,
    noted: Vec<Kind>,
}

impl Recorder {
    /// Creates `path` for the run of robot `robot` on `mission` starting at `now_ns` (Unix
    /// ns), bounded by `limits`. `hello`, the robot's hello as a wire frame, opens the raw
    /// received bytes, so a replay starts with a handshake.
    pub fn create(
        path: &Path,
        robot: &str,
        mission: &StoredMission,
        hello: Option<&[u8]>,
        now_ns: u64,
        limits: RecordingLimits,
    ) -> Result<Self, RecordingError> {
        let fail = |message: String| RecordingError {
            path: path.to_path_buf(),
            message,
        };
        let file = File::create(path).map_err(|e| fail(e.to_string()))?;
        let mut writer =
            mcap::Writer::new(BufWriter::new(file)).map_err(|e| fail(e.to_string()))?;
        let mut schema_ids = BTreeMap::new();
        let metadata = BTreeMap::from([("robot".to_string(), robot.to_string())]);
        let mut channels = BTreeMap::new();
        for channel in topics::RECORDED {
            let schema_id = match channel.schema {
                None => 0,
                Some(name) => match schema_ids.get(name) {
                    Some(&id) => id,
                    None => {
                        let schema = topics::json_schema(name).unwrap_or_default();
                        let id = writer
                            .add_schema(name, "jsonschema", schema.as_bytes())
                            .map_err(|e| fail(e.to_string()))?;
                        schema_ids.insert(name, id);
                        id
                    }
                },
            };
            let id = writer
                .add_channel(schema_id, channel.topic, channel.encoding, &metadata)
                .map_err(|e| fail(e.to_string()))?;
            channels.insert(channel.topic, id);
        }
        let mut recorder = Self {
            path: path.to_path_buf(),
            writer,
            channels,
            sequence: 0,
            last_flush_ns: now_ns,
            track: Vec::new(),
            track_every: 1,
            track_seen: 0,
            limits,
            budget: Budget {
                poses: Bucket::full(f64::from(limits.poses_per_s), now_ns),
                rx: Bucket::full(limits.raw_bytes_per_s as f64, now_ns),
                tx: Bucket::full(limits.raw_bytes_per_s as f64, now_ns),
                messages: Bucket::full(f64::from(limits.messages_per_s), now_ns),
            },
            dropped: Dropped::default(),
            written: 0,
            noted: Vec::new(),
        };
        recorder.json(
            topics::MISSION,
            now_ns,
            &serde_json::to_value(mission).unwrap_or_default(),
        );
        if let Some(hello) = hello {
            recorder.rx(now_ns, hello);
        }
        let reference = topics::path(now_ns, mission.waypoints.iter().map(|p| (p.x, p.y)));
        recorder.json(topics::REFERENCE, now_ns, &reference);
        Ok(recorder)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// True if a message of `kind` and `size` bytes at `now_ns` is within the limits (`units`
    /// taken from its bucket if so: 1 a message or pose, the link bytes of raw bytes); counts it as dropped if not (and says so on `/events` the
    /// first time of its kind, or when the total size is reached).
    fn admit(&mut self, kind: Kind, now_ns: u64, size: u64, units: f64) -> bool {
        if self.dropped.truncated.is_some() {
            self.dropped.truncated = self.dropped.truncated.map(|n| n + 1);
            return false;
        }
        let limits = self.limits;
        if self.written + size > limits.total_bytes {
            self.dropped.truncated = Some(1);
            let note = serde_json::json!({
                "type": "recording", "event": "truncated", "limit_bytes": limits.total_bytes,
            });
            self.json(topics::EVENTS, now_ns, &note);
            return false;
        }
        let budget = &mut self.budget;
        let within = match kind {
            Kind::Pose => budget
                .poses
                .take(now_ns, f64::from(limits.poses_per_s), units),
            Kind::Rx => budget.rx.take(now_ns, limits.raw_bytes_per_s as f64, units),
            Kind::Tx => budget.tx.take(now_ns, limits.raw_bytes_per_s as f64, units),
            Kind::Message => budget
                .messages
                .take(now_ns, f64::from(limits.messages_per_s), units),
        };
        if !within {
            match kind {
                Kind::Pose => self.dropped.poses += 1,
                Kind::Rx => self.dropped.rx_bytes += size,
                Kind::Tx => self.dropped.tx_bytes += size,
                Kind::Message => self.dropped.messages += 1,
            }
            if !self.noted.contains(&kind) {
                self.noted.push(kind);
                let note = serde_json::json!({
                    "type": "recording", "event": "decimated", "what": kind.name(),
                    "limit": self.limit_text(kind),
                });
                self.json(topics::EVENTS, now_ns, &note);
            }
            return false;
        }
        true
    }

    fn limit_text(&self, kind: Kind) -> String {
        match kind {
            Kind::Pose => format!("{}/s", self.limits.poses_per_s),
            Kind::Rx | Kind::Tx => format!("{} KiB/s", self.limits.raw_bytes_per_s / 1024),
            Kind::Message => format!("{}/s", self.limits.messages_per_s),
        }
    }

    /// What the limits dropped, in words; `None` if nothing was.
    pub fn limited(&self) -> Option<String> {
        let d = &self.dropped;
        let mut parts = Vec::new();
        for (kind, count) in [
            (Kind::Pose, d.poses),
            (Kind::Rx, d.rx_bytes),
            (Kind::Tx, d.tx_bytes),
            (Kind::Message, d.messages),
        ] {
            if count > 0 {
                parts.push(format!(
                    "{count} {} over {} dropped",
                    kind.name(),
                    self.limit_text(kind)
                ));
            }
        }
        if let Some(n) = d.truncated {
            let total = self.limits.total_bytes;
            let size = if total >= 1 << 20 && total.is_multiple_of(1 << 20) {
                format!("{} MiB", total >> 20)
            } else {
                format!("{total} bytes")
            };
            parts.push(format!(
                "truncated at {size}: the last {n} messages dropped"
            ));
        }
        (!parts.is_empty()).then(|| parts.join("; "))
    }

    fn write(&mut self, topic: &str, now_ns: u64, data: &[u8]) {
        let Some(&channel_id) = self.channels.get(topic) else {
            return;
        };
        self.written += data.len() as u64 + MESSAGE_OVERHEAD;
        self.sequence += 1;
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: now_ns,
            publish_time: now_ns,
        };
        let result = self
            .writer
            .write_to_known_channel(&header, data)
            .and_then(|()| {
                if now_ns.saturating_sub(self.last_flush_ns) >= 1_000_000_000 {
                    self.last_flush_ns = now_ns;
                    self.writer.flush()
                } else {
                    Ok(())
                }
            });
        if let Err(error) = result {
            tracing::error!(path = %self.path.display(), %error, "recording write failed");
        }
    }

    fn json(&mut self, topic: &str, now_ns: u64, value: &Value) {
        self.write(topic, now_ns, value.to_string().as_bytes());
    }

    /// Records a pose sample with its metrics, within the limits.
    pub fn pose(&mut self, now_ns: u64, pose: &PoseView) {
        let messages: Vec<(&str, String)> = topics::pose_messages(now_ns, "base_link", pose)
            .into_iter()
            .map(|(topic, message)| (topic, message.to_string()))
            .collect();
        let size = messages
            .iter()
            .map(|(_, m)| m.len() as u64 + MESSAGE_OVERHEAD)
            .sum();
        if !self.admit(Kind::Pose, now_ns, size, 1.0) {
            return;
        }
        for (topic, message) in messages {
            self.write(topic, now_ns, message.as_bytes());
        }
        self.track_point([pose.x, pose.y]);
    }

    /// Keeps a point of the driven track: every `track_every`-th pose, halving the points
    /// (and doubling the step) when they reach [`MAX_TRACK_POINTS`].
    fn track_point(&mut self, point: [f64; 2]) {
        self.track_seen += 1;
        if !(self.track_seen - 1).is_multiple_of(self.track_every) {
            return;
        }
        if self.track.len() >= MAX_TRACK_POINTS {
            let mut i = 0;
            self.track.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            self.track_every *= 2;
        }
        self.track.push(point);
    }

    /// Records an event (mission, link, command, upload), within the limits.
    pub fn event(&mut self, now_ns: u64, event: &Value) {
        self.limited_json(topics::EVENTS, now_ns, event);
    }

    /// Records link statistics, within the limits.
    pub fn link_stats(&mut self, now_ns: u64, stats: &Value) {
        self.limited_json(topics::LINK, now_ns, stats);
    }

    fn limited_json(&mut self, topic: &str, now_ns: u64, value: &Value) {
        let text = value.to_string();
        if self.admit(
            Kind::Message,
            now_ns,
            text.len() as u64 + MESSAGE_OVERHEAD,
            1.0,
        ) {
            self.write(topic, now_ns, text.as_bytes());
        }
    }

    /// Records bytes received from the robot, within the limits.
    pub fn rx(&mut self, now_ns: u64, bytes: &[u8]) {
        self.raw(Kind::Rx, topics::RX, now_ns, bytes);
    }

    /// Records a frame sent to the robot, within the limits.
    pub fn tx(&mut self, now_ns: u64, bytes: &[u8]) {
        self.raw(Kind::Tx, topics::TX, now_ns, bytes);
    }

    /// Records link bytes on `topic`, the rate counting the bytes, the total the message.
    fn raw(&mut self, kind: Kind, topic: &str, now_ns: u64, bytes: &[u8]) {
        let message = topics::raw_message(now_ns, bytes);
        let size = message.len() as u64 + MESSAGE_OVERHEAD;
        if self.admit(kind, now_ns, size, bytes.len() as f64) {
            self.write(topic, now_ns, &message);
        }
    }

    /// Writes the driven track and, if the limits dropped anything, a `waylink.limits`
    /// metadata record saying what; then finishes and indexes the file. Answers the file and
    /// what the limits dropped ([`Self::limited`]).
    pub fn finish(mut self, now_ns: u64) -> Result<(PathBuf, Option<String>), RecordingError> {
        let track = topics::path(now_ns, self.track.iter().map(|p| (p[0], p[1])));
        self.json(topics::TRACK, now_ns, &track);
        let limited = self.limited();
        let path = self.path.clone();
        let fail = |e: mcap::McapError| RecordingError {
            path: path.clone(),
            message: e.to_string(),
        };
        if let Some(text) = &limited {
            let metadata = mcap::records::Metadata {
                name: "waylink.limits".into(),
                metadata: BTreeMap::from([("dropped".to_string(), text.clone())]),
            };
            self.writer.write_metadata(&metadata).map_err(fail)?;
        }
        self.writer.finish().map_err(fail)?;
        Ok((path, limited))
    }
}

/// What a replay needs from a recording: the mission and the received bytes with their times.
pub struct Replay {
    /// The mission the run drove.
    pub mission: Option<StoredMission>,
    /// Received bytes, with their log times in ns.
    pub rx: Vec<(u64, Vec<u8>)>,
}

/// Reads a recording for replay (a recording cut short is read up to its last chunk).
pub fn read_replay(path: &Path) -> Result<Replay, RecordingError> {
    let fail = |message: String| RecordingError {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|e| fail(e.to_string()))?;
    let mut replay = Replay {
        mission: None,
        rx: Vec::new(),
    };
    for message in stream {
        let Ok(message) = message else { break };
        match message.channel.topic.as_str() {
            topics::MISSION => replay.mission = serde_json::from_slice(&message.data).ok(),
            topics::RX => {
                let encoding = &message.channel.message_encoding;
                if let Some(bytes) = topics::raw_bytes(encoding, &message.data) {
                    replay.rx.push((message.log_time, bytes));
                }
            }
            _ => {}
        }
    }
    if replay.rx.is_empty() {
        return Err(fail("no received bytes to replay".into()));
    }
    Ok(replay)
}

/// Samples [`read_samples`] answers at most: past that every other one is dropped.
pub const MAX_SAMPLES: usize = 10_000;

/// A run's telemetry samples as its recording holds them, column by column (`GET
/// /api/runs/{id}/samples`): for the browser's replay and charts of a finished run.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct Samples {
    /// Every how many recorded samples one is kept (1, or a power of two past [`MAX_SAMPLES`]).
    pub every: usize,
    /// Robot time, ms (for a recording made before its metrics carried it: the receive time,
    /// ms after the first sample).
    pub t_ms: Vec<f64>,
    /// Position, mm.
    pub x: Vec<f64>,
    /// Position, mm.
    pub y: Vec<f64>,
    /// Heading, rad.
    pub theta: Vec<f64>,
    /// Commanded linear velocity, mm/s.
    pub v_cmd: Vec<f64>,
    /// Linear velocity measured from the wheel steps, mm/s.
    pub v_meas: Vec<f64>,
    /// Cross-track error, mm (`null` where not scored).
    pub cross_track_error_mm: Vec<Option<f64>>,
    /// The waypoint the robot drove to.
    pub target: Vec<u64>,
}

impl Samples {
    fn push(&mut self, t_ms: f64, theta: f64, metrics: &Value) {
        let number = |name: &str| metrics[name].as_f64().unwrap_or(f64::NAN);
        self.t_ms.push(t_ms);
        self.x.push(number("x_mm"));
        self.y.push(number("y_mm"));
        self.theta.push(theta);
        self.v_cmd.push(number("v_cmd"));
        self.v_meas.push(number("v_meas"));
        self.cross_track_error_mm
            .push(metrics["cross_track_error_mm"].as_f64());
        self.target.push(metrics["target"].as_u64().unwrap_or(0));
    }

    /// Keeps every other sample.
    fn halve(&mut self) {
        fn keep_even<T>(column: &mut Vec<T>) {
            let mut i = 0;
            column.retain(|_| {
                i += 1;
                i % 2 == 1
            });
        }
        keep_even(&mut self.t_ms);
        keep_even(&mut self.x);
        keep_even(&mut self.y);
        keep_even(&mut self.theta);
        keep_even(&mut self.v_cmd);
        keep_even(&mut self.v_meas);
        keep_even(&mut self.cross_track_error_mm);
        keep_even(&mut self.target);
        self.every *= 2;
    }
}

/// Reads the pose samples of a recording: each `/metrics` message with the heading of the
/// `/pose` before it. Reads the file a chunk at a time; keeps at most [`MAX_SAMPLES`] (evenly
/// spaced). A recording cut short is read up to its last chunk.
pub fn read_samples(path: &Path) -> Result<Samples, RecordingError> {
    use mcap::records::Record;
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    use std::io::Read;

    let fail = |message: String| RecordingError {
        path: path.to_path_buf(),
        message,
    };
    let mut file = File::open(path).map_err(|e| fail(e.to_string()))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_record_length_limit(64 << 20),
    );
    let mut topics_by_id: BTreeMap<u16, String> = BTreeMap::new();
    let mut samples = Samples {
        every: 1,
        ..Samples::default()
    };
    let (mut seen, mut theta, mut first_ns) = (0usize, 0.0, None);
    while let Some(event) = reader.next_event() {
        // A recording cut short ends in a partial record: what came before it stands.
        let Ok(event) = event else { break };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let read = file
                    .read(reader.insert(need))
                    .map_err(|e| fail(e.to_string()))?;
                if read == 0 {
                    break;
                }
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => match mcap::parse_record(opcode, data) {
                Ok(Record::Channel(channel)) => {
                    topics_by_id.insert(channel.id, channel.topic);
                }
                Ok(Record::Message { header, data }) => {
                    let topic = topics_by_id.get(&header.channel_id).map(String::as_str);
                    if topic == Some(topics::POSE) {
                        let pose: Value = serde_json::from_slice(&data).unwrap_or_default();
                        let q = &pose["pose"]["orientation"];
                        let (z, w) = (
                            q["z"].as_f64().unwrap_or(0.0),
                            q["w"].as_f64().unwrap_or(1.0),
                        );
                        theta = 2.0 * z.atan2(w);
                    } else if topic == Some(topics::METRICS) {
                        let first = *first_ns.get_or_insert(header.log_time);
                        seen += 1;
                        if !(seen - 1).is_multiple_of(samples.every) {
                            continue;
                        }
                        if samples.t_ms.len() >= MAX_SAMPLES {
                            samples.halve();
                            if !(seen - 1).is_multiple_of(samples.every) {
                                continue;
                            }
                        }
                        let metrics: Value = serde_json::from_slice(&data).unwrap_or_default();
                        let received_ms = header.log_time.saturating_sub(first) as f64 / 1e6;
                        let t_ms = metrics["t_ms"].as_f64().unwrap_or(received_ms);
                        samples.push(t_ms, theta, &metrics);
                    }
                }
                _ => {}
            },
        }
    }
    Ok(samples)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::MissionId;
    use waylink_firmware::Point;

    #[test]
    fn samples_past_the_limit_are_kept_evenly_spaced() {
        let dir = std::env::temp_dir().join(format!(
            "waylink-samples-{}-{}",
            std::process::id(),
            rand::random::<u64>()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let mission = StoredMission::new(
            MissionId::new(1),
            &[Point { x: 0.0, y: 0.0 }, Point { x: 1.0, y: 0.0 }],
        );
        let mut recorder =
            Recorder::create(&path, "emu", &mission, None, 0, RecordingLimits::default()).unwrap();
        let count = 2 * MAX_SAMPLES + 7;
        for i in 0..count {
            let pose = PoseView {
                t_ms: 1000 + i as u32 * 5,
                x: i as f64,
                y: -1.0,
                theta: -0.5,
                v_cmd: 40.0,
                omega_cmd: 0.0,
                v_meas: 39.0,
                omega_meas: 0.0,
                target: 1,
                cross_track_error_mm: (i % 2 == 0).then_some(1.5),
            };
            recorder.pose(i as u64 * 5_000_000, &pose);
        }
        recorder.finish(count as u64 * 5_000_000).unwrap();
        let samples = read_samples(&path).unwrap();
        assert_eq!(samples.every, 4);
        assert_eq!(samples.t_ms.len(), count.div_ceil(4));
        assert!(samples.t_ms.len() <= MAX_SAMPLES);
        for (k, t) in samples.t_ms.iter().enumerate() {
            assert_eq!(*t, 1000.0 + (k * 4 * 5) as f64);
            assert_eq!(samples.x[k], (k * 4) as f64);
        }
        assert!(samples.theta.iter().all(|t| (t + 0.5).abs() < 1e-9));
        assert_eq!(samples.cross_track_error_mm[0], Some(1.5));
        assert_eq!(samples.v_meas[0], 39.0);
        // Cut short, the file reads up to its last complete chunk.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let cut = read_samples(&path).unwrap();
        let kept = cut.t_ms.len() * cut.every;
        assert!(kept > count / 4 && kept < count, "{kept} of {count}");
        let expected: Vec<f64> = (0..100)
            .map(|k| 1000.0 + (k * cut.every * 5) as f64)
            .collect();
        assert_eq!(cut.t_ms[..100], expected[..]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_recording_past_its_total_size_is_truncated_and_says_so() {
        let dir = std::env::temp_dir().join(format!(
            "waylink-rec-{}-{}",
            std::process::id(),
            rand::random::<u64>()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let mission = StoredMission::new(
            MissionId::new(1),
            &[Point { x: 0.0, y: 0.0 }, Point { x: 1.0, y: 0.0 }],
        );
        let limits = RecordingLimits {
            total_bytes: 10_000,
            ..RecordingLimits::default()
        };
        let mut recorder = Recorder::create(&path, "emu", &mission, None, 0, limits).unwrap();
        // 100 bytes every 10 ms, within the rate: the total stops it after ~10 KB.
        for i in 0..1000u64 {
            recorder.rx(i * 10_000_000, &[0u8; 100]);
        }
        let (file, limited) = recorder.finish(10_000_000_000).unwrap();
        let limited = limited.expect("truncated");
        assert!(limited.starts_with("truncated at 10000 bytes"), "{limited}");
        let bytes = std::fs::read(&file).unwrap();
        let mut kept = 0;
        let mut truncated = false;
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            match message.channel.topic.as_str() {
                topics::RX => kept += message.data.len(),
                topics::EVENTS => truncated |= message.data.windows(9).any(|w| w == b"truncated"),
                _ => {}
            }
        }
        assert!(kept <= 10_000 && kept > 5_000, "{kept} bytes kept");
        assert!(truncated, "the truncation is an event of the recording");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
