//! Commands with acknowledgement: the ground's [`CommandClient`] resends until the robot
//! answers; the robot's [`CommandDeduper`] makes a resent command take effect once.

use crate::message::AckResult;

/// Remembers the answers to the most recent commands, so a retransmitted command (same id)
/// is answered again without being executed twice.
#[derive(Debug, Clone, Default)]
pub struct CommandDeduper {
    recent: heapless::Deque<(u16, AckResult), 16>,
}

impl CommandDeduper {
    /// An empty history.
    pub fn new() -> Self {
        Self::default()
    }

    /// The answer already given to command `id`, if it was seen recently.
    pub fn answered(&self, id: u16) -> Option<AckResult> {
        self.recent
            .iter()
            .find(|(seen, _)| *seen == id)
            .map(|(_, result)| *result)
    }

    /// Records the answer given to command `id`.
    pub fn record(&mut self, id: u16, result: AckResult) {
        if self.recent.is_full() {
            self.recent.pop_front();
        }
        self.recent.push_back((id, result)).ok();
    }

    /// Forgets every answer (when a new ground session says hello).
    pub fn clear(&mut self) {
        self.recent.clear();
    }
}

/// How a command ended, as seen by the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandOutcome {
    /// The robot answered.
    Answered(AckResult),
    /// No answer after every retry.
    TimedOut {
        /// Transmissions made.
        attempts: u8,
    },
}

#[cfg(feature = "alloc")]
pub use client::CommandClient;

#[cfg(feature = "alloc")]
mod client {
    use alloc::collections::VecDeque;

    use super::*;
    use crate::message::{Command, GroundMessage, RobotMessage};
    use crate::retry::{Millis, Pending, RetryPolicy, RttEstimator};

    /// Sends commands one at a time, in order, resending each until it is acknowledged.
    pub struct CommandClient {
        rtt: RttEstimator,
        next_id: u16,
        queue: VecDeque<(u16, Command)>,
        in_flight: Option<(u16, Command, Pending)>,
        outcomes: VecDeque<(u16, Command, CommandOutcome)>,
        retransmissions: u64,
    }

    impl CommandClient {
        /// A client whose first command gets id `first_id`.
        pub fn new(policy: RetryPolicy, first_id: u16) -> Self {
            Self {
                rtt: RttEstimator::new(policy),
                next_id: first_id,
                queue: VecDeque::new(),
                in_flight: None,
                outcomes: VecDeque::new(),
                retransmissions: 0,
            }
        }

        /// Queues `command` and returns its id.
        pub fn submit(&mut self, command: Command) -> u16 {
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1);
            self.queue.push_back((id, command));
            id
        }

        /// Drops every queued and in-flight command, reporting each as timed out with the
        /// attempts made (for a link that went away).
        pub fn abandon_all(&mut self) {
            if let Some((id, command, pending)) = self.in_flight.take() {
                self.outcomes.push_back((
                    id,
                    command,
                    CommandOutcome::TimedOut {
                        attempts: pending.attempts,
                    },
                ));
            }
            while let Some((id, command)) = self.queue.pop_front() {
                self.outcomes
                    .push_back((id, command, CommandOutcome::TimedOut { attempts: 0 }));
            }
        }

        /// Commands resent since creation.
        pub fn retransmissions(&self) -> u64 {
            self.retransmissions
        }

        /// Smoothed round-trip time of commands, ms.
        pub fn srtt_ms(&self) -> Option<f32> {
            self.rtt.srtt_ms()
        }

        /// Adds a round trip of a small frame measured elsewhere on this link (the
        /// heartbeats), so the first command is not timed by the initial guess.
        pub fn observe_round_trip(&mut self, rtt_ms: u64) {
            self.rtt.sample(rtt_ms);
        }

        /// The next message to send at `now`, if any.
        pub fn poll_transmit(&mut self, now: Millis) -> Option<GroundMessage> {
            if self.in_flight.is_none() {
                let (id, command) = self.queue.pop_front()?;
                self.in_flight = Some((id, command, Pending::default()));
            }
            let (id, command, pending) = self.in_flight.as_mut()?;
            if pending.exhausted(now, &self.rtt) {
                let outcome = CommandOutcome::TimedOut {
                    attempts: pending.attempts,
                };
                self.outcomes.push_back((*id, *command, outcome));
                self.in_flight = None;
                return self.poll_transmit(now);
            }
            if now < pending.due_at(&self.rtt) {
                return None;
            }
            if pending.attempts > 0 {
                self.retransmissions += 1;
            }
            pending.sent(now);
            Some(GroundMessage::Command {
                id: *id,
                command: *command,
            })
        }

        /// When [`poll_transmit`](Self::poll_transmit) next needs calling, if nothing arrives.
        pub fn poll_timeout(&self) -> Option<Millis> {
            match &self.in_flight {
                Some((_, _, pending)) => Some(pending.due_at(&self.rtt)),
                None if !self.queue.is_empty() => Some(0),
                None => None,
            }
        }

        /// Handles a robot message; acks of the command in flight complete it.
        pub fn on_message(&mut self, now: Millis, message: &RobotMessage) {
            let RobotMessage::Ack { id, result } = *message else {
                return;
            };
            if let Some((in_flight, command, pending)) = self.in_flight
                && in_flight == id
            {
                pending.answered(now, &mut self.rtt);
                self.outcomes
                    .push_back((id, command, CommandOutcome::Answered(result)));
                self.in_flight = None;
            }
        }

        /// The next finished command: its id, the command, and how it ended.
        pub fn poll_outcome(&mut self) -> Option<(u16, Command, CommandOutcome)> {
            self.outcomes.pop_front()
        }
    }
}
