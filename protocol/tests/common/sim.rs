//! A ground uploader and a robot receiver wired through two seeded simulated channels,
//! shared by the mission-transfer tests and the upload benchmark.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use waylink_protocol::sim::{LinkModel, SimLink};
use waylink_protocol::*;

pub type Receiver = MissionReceiver<1024>;

/// A ground uploader and a robot receiver joined by two simulated channels.
pub struct Pair {
    pub uploader: MissionUploader,
    pub receiver: Box<Receiver>,
    pub up: SimLink,
    pub down: SimLink,
    ground_encoder: FrameEncoder,
    robot_encoder: FrameEncoder,
    ground_decoder: FrameDecoder<RobotMessage>,
    robot_decoder: FrameDecoder<GroundMessage>,
    pub now: u64,
    pub switches: usize,
    pub bytes_up: u64,
    pub timeline: Timeline,
}

/// When an upload passed its stages and how busy the wire to the robot was, ms.
#[derive(Debug, Clone, Copy, Default)]
pub struct Timeline {
    /// The first chunk was sent (the begin was answered).
    pub first_chunk: Option<u64>,
    /// Every chunk was acknowledged.
    pub all_acked: Option<u64>,
    /// Milliseconds from the first chunk to the last acknowledgement (or the end) with
    /// nothing on the wire to the robot.
    pub idle_wire: u64,
    /// Commits sent.
    pub commits: u64,
}

impl Pair {
    pub fn new(up: LinkModel, down: LinkModel, seed: u64) -> Self {
        Self {
            uploader: MissionUploader::new(UploadConfig::default()),
            receiver: Box::new(Receiver::new(1024, 10_000)),
            up: SimLink::new(up, seed.wrapping_mul(2)),
            down: SimLink::new(down, seed.wrapping_mul(2) + 1),
            ground_encoder: FrameEncoder::new(),
            robot_encoder: FrameEncoder::new(),
            ground_decoder: FrameDecoder::new(),
            robot_decoder: FrameDecoder::new(),
            now: 0,
            switches: 0,
            bytes_up: 0,
            timeline: Timeline::default(),
        }
    }

    /// Advances one millisecond.
    pub fn step(&mut self) {
        let now = self.now;
        let mut buf = [0u8; MAX_FRAME_LEN];
        let timeline = &mut self.timeline;
        if timeline.first_chunk.is_some()
            && timeline.all_acked.is_none()
            && self.up.wire_free_at() < now
        {
            timeline.idle_wire += 1;
        }
        while let Some(message) = self.uploader.poll_transmit(now) {
            match message {
                GroundMessage::MissionChunk { .. } => {
                    timeline.first_chunk = timeline.first_chunk.or(Some(now));
                }
                GroundMessage::MissionCommit { .. } => timeline.commits += 1,
                _ => {}
            }
            let frame = self.ground_encoder.encode(&message, &mut buf).unwrap();
            self.bytes_up += frame.len() as u64;
            self.up.send(now, frame);
        }
        while let Some(arrived) = self.up.receive(now) {
            let mut input = &arrived[..];
            while let Some(result) = self.robot_decoder.decode_next(&mut input) {
                let Ok(frame) = result else { continue };
                let received = self.receiver.on_message(now, &frame.message, false);
                self.switches += usize::from(received.switched);
                if let Some(reply) = received.reply {
                    let bytes = self.robot_encoder.encode(&reply, &mut buf).unwrap();
                    self.down.send(now, bytes);
                }
            }
        }
        self.receiver.poll(now);
        while let Some(arrived) = self.down.receive(now) {
            let mut input = &arrived[..];
            while let Some(result) = self.ground_decoder.decode_next(&mut input) {
                if let Ok(frame) = result {
                    self.uploader.on_message(now, &frame.message);
                }
            }
        }
        if let UploadStatus::Uploading { acked, total, .. } = self.uploader.status()
            && acked == total
        {
            self.timeline.all_acked = self.timeline.all_acked.or(Some(now));
        }
        self.now += 1;
    }

    /// Runs an upload to its end (or `limit_ms`) and returns its final status.
    pub fn upload(&mut self, mission_id: u32, points: Vec<Point>, limit_ms: u64) -> UploadStatus {
        self.timeline = Timeline::default();
        self.uploader
            .start(self.now, mission_id, points, self.receiver.capacity());
        let deadline = self.now + limit_ms;
        while self.now < deadline {
            if !matches!(self.uploader.status(), UploadStatus::Uploading { .. }) {
                break;
            }
            self.step();
        }
        self.uploader.status()
    }

    /// Lets stragglers arrive.
    pub fn drain(&mut self, ms: u64) {
        for _ in 0..ms {
            self.step();
        }
    }
}

pub fn waypoints(count: usize, seed: u64) -> Vec<Point> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| Point {
            x: rng.random_range(0.0..2000.0),
            y: rng.random_range(0.0..2000.0),
        })
        .collect()
}
