//! Run recordings in MCAP: pose samples, mission events and command outcomes, link statistics,
//! and the raw link bytes in both directions with their times (a tlog, but in MCAP). Poses use
//! Foxglove's well-known schemas (the channels of [`crate::topics`]), so Foxglove opens a
//! recording with no setup.
//!
//! The writer finishes a chunk every second, so a recording cut short by a crash stays
//! readable up to its last chunk; the run's end finishes and indexes the file.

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

/// An MCAP recording being written.
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    last_flush_ns: u64,
    track: Vec<[f64; 2]>,
}

impl Recorder {
    /// Creates `path` for the run of robot `robot` on `mission` starting at `now_ns` (Unix
    /// ns). `hello`, the robot's hello as a wire frame, opens the raw received bytes, so a replay
    /// starts with a handshake.
    pub fn create(
        path: &Path,
        robot: &str,
        mission: &StoredMission,
        hello: Option<&[u8]>,
        now_ns: u64,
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

    fn write(&mut self, topic: &str, now_ns: u64, data: &[u8]) {
        let Some(&channel_id) = self.channels.get(topic) else {
            return;
        };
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

    /// Records a pose sample with its metrics.
    pub fn pose(&mut self, now_ns: u64, pose: &PoseView) {
        for (topic, message) in topics::pose_messages(now_ns, "base_link", pose) {
            self.json(topic, now_ns, &message);
        }
        if self.track.len() < crate::runs::MAX_TRACK_POINTS {
            self.track.push([pose.x, pose.y]);
        }
    }

    /// Records an event (mission, link, command, upload).
    pub fn event(&mut self, now_ns: u64, event: &Value) {
        self.json(topics::EVENTS, now_ns, event);
    }

    /// Records link statistics.
    pub fn link_stats(&mut self, now_ns: u64, stats: &Value) {
        self.json(topics::LINK, now_ns, stats);
    }

    /// Records bytes received from the robot.
    pub fn rx(&mut self, now_ns: u64, bytes: &[u8]) {
        self.write(topics::RX, now_ns, bytes);
    }

    /// Records a frame sent to the robot.
    pub fn tx(&mut self, now_ns: u64, bytes: &[u8]) {
        self.write(topics::TX, now_ns, bytes);
    }

    /// Writes the driven track, then finishes and indexes the file.
    pub fn finish(mut self, now_ns: u64) -> Result<PathBuf, RecordingError> {
        let track = topics::path(now_ns, self.track.iter().map(|p| (p[0], p[1])));
        self.json(topics::TRACK, now_ns, &track);
        self.writer.finish().map_err(|e| RecordingError {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        Ok(self.path)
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
            topics::RX => replay
                .rx
                .push((message.log_time, message.data.into_owned())),
            _ => {}
        }
    }
    if replay.rx.is_empty() {
        return Err(fail("no received bytes to replay".into()));
    }
    Ok(replay)
}
