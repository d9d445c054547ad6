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
    /// A stop submitted after this command (a start or resume) cancelled it before the robot
    /// answered; it is not sent again.
    Cancelled {
        /// Id of the stop.
        by: u16,
    },
}

/// Commands a [`CommandClient`] holds (queued, in flight and stops) unless told otherwise.
pub const COMMAND_QUEUE_CAPACITY: usize = 8;

/// Why a [`CommandClient`] refused a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SubmitError {
    /// As many commands as the client holds are waiting for the robot's answer.
    #[error("{capacity} commands are already waiting for the robot's answer")]
    QueueFull {
        /// Commands the client holds.
        capacity: usize,
    },
}

#[cfg(feature = "alloc")]
pub use client::CommandClient;

#[cfg(feature = "alloc")]
mod client {
    use alloc::collections::VecDeque;
    use alloc::vec::Vec;

    use super::*;
    use crate::message::{Command, GroundMessage, RobotMessage};
    use crate::retry::{Millis, Pending, RetryPolicy, RttEstimator};

    /// A stop on its way: sent ahead of everything else, retried on its own schedule.
    struct PendingStop {
        /// The id sent to the robot.
        id: u16,
        /// Ids of further stops submitted meanwhile; they end with the first one.
        joined: Vec<u16>,
        pending: Pending,
    }

    /// Sends commands one at a time, in order, resending each until it is acknowledged;
    /// [`Command::Stop`] overtakes them all.
    ///
    /// A stop is sent at once, whatever waits ahead of it, and retried on its own timer
    /// beside the command in flight. It cancels every start and resume not yet answered (a
    /// retransmitted start must not undo the stop). At most `capacity` commands are held;
    /// beyond that [`submit`](Self::submit) refuses.
    pub struct CommandClient {
        rtt: RttEstimator,
        next_id: u16,
        capacity: usize,
        queue: VecDeque<(u16, Command)>,
        in_flight: Option<(u16, Command, Pending)>,
        stop: Option<PendingStop>,
        outcomes: VecDeque<(u16, Command, CommandOutcome)>,
        retransmissions: u64,
    }

    impl CommandClient {
        /// A client holding [`COMMAND_QUEUE_CAPACITY`] commands whose first command gets id
        /// `first_id`.
        pub fn new(policy: RetryPolicy, first_id: u16) -> Self {
            Self::with_capacity(policy, first_id, COMMAND_QUEUE_CAPACITY)
        }

        /// A client holding at most `capacity` commands (at least 1).
        pub fn with_capacity(policy: RetryPolicy, first_id: u16, capacity: usize) -> Self {
            Self {
                rtt: RttEstimator::new(policy),
                next_id: first_id,
                capacity: capacity.max(1),
                queue: VecDeque::new(),
                in_flight: None,
                stop: None,
                outcomes: VecDeque::new(),
                retransmissions: 0,
            }
        }

        /// Commands held: queued, in flight and stops waiting for their answer.
        pub fn held(&self) -> usize {
            self.queue.len()
                + usize::from(self.in_flight.is_some())
                + self.stop.as_ref().map_or(0, |s| 1 + s.joined.len())
        }

        /// Queues `command` (a stop goes ahead of everything) and returns its id, or refuses
        /// when the client already holds its capacity.
        pub fn submit(&mut self, command: Command) -> Result<u16, SubmitError> {
            if self.held() >= self.capacity {
                return Err(SubmitError::QueueFull {
                    capacity: self.capacity,
                });
            }
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1);
            if command == Command::Stop {
                self.cancel_motion(id);
                match self.stop.as_mut() {
                    Some(stop) => stop.joined.push(id),
                    None => {
                        self.stop = Some(PendingStop {
                            id,
                            joined: Vec::new(),
                            pending: Pending::default(),
                        })
                    }
                }
            } else {
                self.queue.push_back((id, command));
            }
            Ok(id)
        }

        /// Ends every start and resume not yet answered as cancelled by stop `by`.
        fn cancel_motion(&mut self, by: u16) {
            let moves = |command: &Command| matches!(command, Command::Start | Command::Resume);
            if let Some((id, command, _)) = self.in_flight.filter(|(_, c, _)| moves(c)) {
                self.outcomes
                    .push_back((id, command, CommandOutcome::Cancelled { by }));
                self.in_flight = None;
            }
            let outcomes = &mut self.outcomes;
            self.queue.retain(|&(id, command)| {
                let keep = !moves(&command);
                if !keep {
                    outcomes.push_back((id, command, CommandOutcome::Cancelled { by }));
                }
                keep
            });
        }

        /// Ends the stop and every stop joined to it with `outcome`.
        fn finish_stop(&mut self, outcome: CommandOutcome) {
            if let Some(stop) = self.stop.take() {
                for id in core::iter::once(stop.id).chain(stop.joined) {
                    self.outcomes.push_back((id, Command::Stop, outcome));
                }
            }
        }

        /// Drops every queued and in-flight command, reporting each as timed out with the
        /// attempts made (for a link that went away).
        pub fn abandon_all(&mut self) {
            if let Some(attempts) = self.stop.as_ref().map(|s| s.pending.attempts) {
                self.finish_stop(CommandOutcome::TimedOut { attempts });
            }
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

        /// The next message to send at `now`, if any: a due stop first, then the command in
        /// flight (or the next queued one).
        pub fn poll_transmit(&mut self, now: Millis) -> Option<GroundMessage> {
            self.poll_stop(now).or_else(|| self.poll_queue(now))
        }

        fn poll_stop(&mut self, now: Millis) -> Option<GroundMessage> {
            let stop = self.stop.as_mut()?;
            if stop.pending.exhausted(now, &self.rtt) {
                let attempts = stop.pending.attempts;
                self.finish_stop(CommandOutcome::TimedOut { attempts });
                return None;
            }
            if now < stop.pending.due_at(&self.rtt) {
                return None;
            }
            if stop.pending.attempts > 0 {
                self.retransmissions += 1;
            }
            stop.pending.sent(now);
            Some(GroundMessage::Command {
                id: stop.id,
                command: Command::Stop,
            })
        }

        fn poll_queue(&mut self, now: Millis) -> Option<GroundMessage> {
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
                return self.poll_queue(now);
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
            let stop = self.stop.as_ref().map(|s| s.pending.due_at(&self.rtt));
            let queue = match &self.in_flight {
                Some((_, _, pending)) => Some(pending.due_at(&self.rtt)),
                None if !self.queue.is_empty() => Some(0),
                None => None,
            };
            stop.into_iter().chain(queue).min()
        }

        /// Handles a robot message; acks of the stop or the command in flight complete them.
        pub fn on_message(&mut self, now: Millis, message: &RobotMessage) {
            let RobotMessage::Ack { id, result } = *message else {
                return;
            };
            if let Some(stop) = self.stop.as_ref().filter(|s| s.id == id) {
                stop.pending.answered(now, &mut self.rtt);
                self.finish_stop(CommandOutcome::Answered(result));
                return;
            }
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
