//! A seeded simulation of one direction of a serial or radio link, for tests and the robot
//! emulator's fault injection: baud-rate pacing, latency, jitter, frame loss, byte
//! corruption, duplication and scripted outages. Sans-IO: frames go in with the time they
//! were sent and come out with the time they arrive.

use alloc::collections::BinaryHeap;
use alloc::vec::Vec;
use core::cmp::Reverse;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};

use crate::Millis;

/// What the link does to frames. The default is a clean 115200-baud line.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkModel {
    /// Line speed in bits per second; 10 bits per byte (8N1). 0 means unpaced.
    pub baud: u32,
    /// Probability that a frame is lost, 0 to 1.
    pub loss: f64,
    /// Probability that each byte is replaced by a random byte, 0 to 1.
    pub corrupt_byte: f64,
    /// Probability that a frame is delivered twice, 0 to 1.
    pub duplicate: f64,
    /// Fixed extra latency, ms.
    pub latency_ms: u32,
    /// Random extra latency, uniform in 0..=jitter, ms. Frames may overtake each other.
    pub jitter_ms: u32,
    /// Windows `[from, to)` of link time during which every frame is lost.
    pub outages: Vec<(Millis, Millis)>,
}

impl Default for LinkModel {
    fn default() -> Self {
        Self {
            baud: 115_200,
            loss: 0.0,
            corrupt_byte: 0.0,
            duplicate: 0.0,
            latency_ms: 0,
            jitter_ms: 0,
            outages: Vec::new(),
        }
    }
}

impl LinkModel {
    /// Bytes per millisecond at the model's baud rate (10 bits per byte).
    pub fn bytes_per_ms(&self) -> f64 {
        f64::from(self.baud) / 10_000.0
    }

    /// True if `at` falls in a scripted outage.
    pub fn in_outage(&self, at: Millis) -> bool {
        self.outages
            .iter()
            .any(|&(from, to)| (from..to).contains(&at))
    }
}

/// Counters of what a [`SimLink`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimLinkStats {
    /// Frames offered.
    pub frames_in: u64,
    /// Frames dropped by random loss.
    pub lost: u64,
    /// Frames dropped during an outage.
    pub blacked_out: u64,
    /// Frames delivered twice.
    pub duplicated: u64,
    /// Bytes replaced.
    pub corrupted_bytes: u64,
    /// Frames delivered (duplicates included).
    pub frames_out: u64,
}

/// One direction of a simulated link.
pub struct SimLink {
    model: LinkModel,
    rng: ChaCha8Rng,
    wire_free_at: f64,
    order: u64,
    in_flight: BinaryHeap<Reverse<(Millis, u64, Vec<u8>)>>,
    stats: SimLinkStats,
}

impl SimLink {
    /// A link behaving as `model`, with its randomness drawn from `seed`.
    pub fn new(model: LinkModel, seed: u64) -> Self {
        Self {
            model,
            rng: ChaCha8Rng::seed_from_u64(seed),
            wire_free_at: 0.0,
            order: 0,
            in_flight: BinaryHeap::new(),
            stats: SimLinkStats::default(),
        }
    }

    /// The model in use.
    pub fn model(&self) -> &LinkModel {
        &self.model
    }

    /// What the link has done so far.
    pub fn stats(&self) -> SimLinkStats {
        self.stats
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && (self.rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }

    /// Sends `frame` at `now`: it occupies the wire for its length at the baud rate after any
    /// frame still being sent, then arrives after the latency, unless a fault takes it.
    pub fn send(&mut self, now: Millis, frame: &[u8]) {
        self.stats.frames_in += 1;
        let start = self.wire_free_at.max(now as f64);
        let rate = self.model.bytes_per_ms();
        self.wire_free_at = if rate > 0.0 {
            start + frame.len() as f64 / rate
        } else {
            start
        };
        if self.model.in_outage(now) {
            self.stats.blacked_out += 1;
            return;
        }
        if self.chance(self.model.loss) {
            self.stats.lost += 1;
            return;
        }
        let copies = if self.chance(self.model.duplicate) {
            self.stats.duplicated += 1;
            2
        } else {
            1
        };
        for _ in 0..copies {
            let mut bytes = frame.to_vec();
            if self.model.corrupt_byte > 0.0 {
                for byte in &mut bytes {
                    if self.chance(self.model.corrupt_byte) {
                        *byte = self.rng.next_u32() as u8;
                        self.stats.corrupted_bytes += 1;
                    }
                }
            }
            let jitter = match self.model.jitter_ms {
                0 => 0,
                j => self.rng.next_u64() % (u64::from(j) + 1),
            };
            let arrival = libm_ceil(self.wire_free_at) + u64::from(self.model.latency_ms) + jitter;
            self.order += 1;
            self.in_flight.push(Reverse((arrival, self.order, bytes)));
        }
    }

    /// The next frame that has arrived by `now`, in arrival order.
    pub fn receive(&mut self, now: Millis) -> Option<Vec<u8>> {
        match self.in_flight.peek() {
            Some(Reverse((at, _, _))) if *at <= now => {
                self.stats.frames_out += 1;
                self.in_flight.pop().map(|Reverse((_, _, bytes))| bytes)
            }
            _ => None,
        }
    }

    /// Frames in flight.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// When the next frame arrives, if any is in flight.
    pub fn next_arrival(&self) -> Option<Millis> {
        self.in_flight.peek().map(|Reverse((at, _, _))| *at)
    }

    /// When the wire is free for the next frame (pacing), ms.
    pub fn wire_free_at(&self) -> Millis {
        libm_ceil(self.wire_free_at)
    }
}

fn libm_ceil(value: f64) -> Millis {
    let truncated = value as Millis;
    if (truncated as f64) < value {
        truncated + 1
    } else {
        truncated
    }
}
