//! A seeded, time-stepped simulated serial link and a ground/robot pair wired through it,
//! shared by the mission-transfer tests and the upload benchmark.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use waylink_protocol::*;

/// What one direction of the link does to frames.
#[derive(Debug, Clone, Copy)]
pub struct LinkModel {
    /// Probability a frame is lost.
    pub loss: f64,
    /// Probability each byte of a frame is replaced by a random byte.
    pub corrupt_byte: f64,
    /// Probability a frame is delivered twice.
    pub duplicate: f64,
    /// Fixed latency, ms.
    pub delay_ms: u64,
    /// Extra random latency 0..=jitter per frame, ms (frames can overtake each other).
    pub jitter_ms: u64,
    /// Wire speed, bytes per ms (115200 baud at 10 bits per byte is 11.52).
    pub bytes_per_ms: f64,
}

impl LinkModel {
    pub fn clean() -> Self {
        Self {
            loss: 0.0,
            corrupt_byte: 0.0,
            duplicate: 0.0,
            delay_ms: 0,
            jitter_ms: 0,
            bytes_per_ms: 11.52,
        }
    }
}

/// One direction of the simulated link.
pub struct Channel {
    model: LinkModel,
    rng: ChaCha8Rng,
    wire_free_at: f64,
    in_flight: Vec<(u64, Vec<u8>)>,
    pub bytes_sent: u64,
}

impl Channel {
    pub fn new(model: LinkModel, seed: u64) -> Self {
        Self {
            model,
            rng: ChaCha8Rng::seed_from_u64(seed),
            wire_free_at: 0.0,
            in_flight: Vec::new(),
            bytes_sent: 0,
        }
    }

    pub fn send(&mut self, now: u64, frame: &[u8]) {
        let start = self.wire_free_at.max(now as f64);
        self.wire_free_at = start + frame.len() as f64 / self.model.bytes_per_ms;
        self.bytes_sent += frame.len() as u64;
        if self.rng.random_bool(self.model.loss) {
            return;
        }
        let copies = if self.rng.random_bool(self.model.duplicate) {
            2
        } else {
            1
        };
        for _ in 0..copies {
            let mut bytes = frame.to_vec();
            for byte in &mut bytes {
                if self.rng.random_bool(self.model.corrupt_byte) {
                    *byte = self.rng.random();
                }
            }
            let jitter = self.rng.random_range(0..=self.model.jitter_ms);
            let at = self.wire_free_at.ceil() as u64 + self.model.delay_ms + jitter;
            self.in_flight.push((at, bytes));
        }
    }

    /// Bytes that arrive at or before `now`, in arrival order.
    pub fn receive(&mut self, now: u64) -> Vec<u8> {
        self.in_flight.sort_by_key(|(at, _)| *at);
        let due = self.in_flight.partition_point(|(at, _)| *at <= now);
        self.in_flight
            .drain(..due)
            .flat_map(|(_, bytes)| bytes)
            .collect()
    }
}

pub type Receiver = MissionReceiver<1024>;

/// A ground uploader and a robot receiver joined by two simulated channels.
pub struct Pair {
    pub uploader: MissionUploader,
    pub receiver: Box<Receiver>,
    pub up: Channel,
    pub down: Channel,
    ground_encoder: FrameEncoder,
    robot_encoder: FrameEncoder,
    ground_decoder: FrameDecoder<RobotMessage>,
    robot_decoder: FrameDecoder<GroundMessage>,
    pub now: u64,
    pub switches: usize,
}

impl Pair {
    pub fn new(up: LinkModel, down: LinkModel, seed: u64) -> Self {
        Self {
            uploader: MissionUploader::new(UploadConfig::default()),
            receiver: Box::new(Receiver::new(1024, 10_000)),
            up: Channel::new(up, seed.wrapping_mul(2)),
            down: Channel::new(down, seed.wrapping_mul(2) + 1),
            ground_encoder: FrameEncoder::new(),
            robot_encoder: FrameEncoder::new(),
            ground_decoder: FrameDecoder::new(),
            robot_decoder: FrameDecoder::new(),
            now: 0,
            switches: 0,
        }
    }

    /// Advances one millisecond.
    pub fn step(&mut self) {
        let now = self.now;
        let mut buf = [0u8; MAX_FRAME_LEN];
        while let Some(message) = self.uploader.poll_transmit(now) {
            let frame = self.ground_encoder.encode(&message, &mut buf).unwrap();
            self.up.send(now, frame);
        }
        let arrived = self.up.receive(now);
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
        self.receiver.poll(now);
        let arrived = self.down.receive(now);
        let mut input = &arrived[..];
        while let Some(result) = self.ground_decoder.decode_next(&mut input) {
            if let Ok(frame) = result {
                self.uploader.on_message(now, &frame.message);
            }
        }
        self.now += 1;
    }

    /// Runs an upload to its end (or `limit_ms`) and returns its final status.
    pub fn upload(&mut self, mission_id: u32, points: Vec<Point>, limit_ms: u64) -> UploadStatus {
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
