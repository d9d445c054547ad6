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
    /// A stop submitted after this command cancelled it before the robot answered; it is not
    /// sent again (if it was sent already, the robot may have carried it out).
    Cancelled {
        /// Id of the stop.
        by: u16,
    },
}

/// Commands a [`CommandClient`] holds besides a stop (queued and in flight) unless told
/// otherwise.
pub const COMMAND_QUEUE_CAPACITY: usize = 8;

/// Why a [`CommandClient`] refused a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SubmitError {
    /// As many commands as the client holds are waiting for the robot's answer (a stop is
    /// never refused).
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

    use super::*;
    use crate::message::{Command, GroundMessage, RobotMessage};
    use crate::retry::{Millis, Pending, RetryPolicy, RttEstimator};

    /// Sends commands one at a time, in order, resending each until it is acknowledged;
    /// [`Command::Stop`] overtakes them all and silences them.
    ///
    /// A stop is never refused. It cancels every command not yet answered (queued or in
    /// flight: each ends [`CommandOutcome::Cancelled`] by it), goes out at once, and while it
    /// is unanswered nothing else is sent: a stop submitted meanwhile joins it (same id), and
    /// commands submitted after it wait until it is answered. It is resent with backoff (at
    /// most [`RetryPolicy::max_timeout_ms`] apart) for as long as it is unanswered: no number
    /// of attempts ends it, only an answer or [`expire_stop`](CommandClient::expire_stop), and
    /// [`abandon_all`](CommandClient::abandon_all) keeps it, to go out again at once. At most
    /// `capacity` other commands are held; beyond that [`submit`](CommandClient::submit)
    /// refuses them.
    pub struct CommandClient {
        rtt: RttEstimator,
        next_id: u16,
        capacity: usize,
        queue: VecDeque<(u16, Command)>,
        in_flight: Option<(u16, Command, Pending)>,
        stop: Option<(u16, Pending)>,
        outcomes: VecDeque<(u16, Command, CommandOutcome)>,
        retransmissions: u64,
    }

    impl CommandClient {
        /// A client holding [`COMMAND_QUEUE_CAPACITY`] commands whose first command gets id
        /// `first_id`.
        pub fn new(policy: RetryPolicy, first_id: u16) -> Self {
            Self::with_capacity(policy, first_id, COMMAND_QUEUE_CAPACITY)
        }

        /// A client holding at most `capacity` commands besides a stop (at least 1).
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

        /// Commands held: queued, in flight and the stop waiting for its answer.
        pub fn held(&self) -> usize {
            self.queue.len()
                + usize::from(self.in_flight.is_some())
                + usize::from(self.stop.is_some())
        }

        /// The id of the stop waiting for its answer, and the transmissions made so far.
        pub fn pending_stop(&self) -> Option<(u16, u8)> {
            self.stop.map(|(id, pending)| (id, pending.attempts))
        }

        /// Queues `command` and returns its id. A stop is never refused: it cancels every
        /// command not yet answered and goes ahead of everything (joining the stop already
        /// waiting, if any, whose id it returns). Other commands are refused when the client
        /// already holds its capacity of them.
        pub fn submit(&mut self, command: Command) -> Result<u16, SubmitError> {
            if command == Command::Stop {
                let id = match self.stop {
                    Some((id, _)) => id,
                    None => self.take_id(),
                };
                self.cancel_all(id);
                self.stop.get_or_insert((id, Pending::default()));
                return Ok(id);
            }
            if self.queue.len() + usize::from(self.in_flight.is_some()) >= self.capacity {
                return Err(SubmitError::QueueFull {
                    capacity: self.capacity,
                });
            }
            let id = self.take_id();
            self.queue.push_back((id, command));
            Ok(id)
        }

        fn take_id(&mut self) -> u16 {
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1);
            id
        }

        /// Ends every command not yet answered as cancelled by stop `by`.
        fn cancel_all(&mut self, by: u16) {
            let cancelled = CommandOutcome::Cancelled { by };
            if let Some((id, command, _)) = self.in_flight.take() {
                self.outcomes.push_back((id, command, cancelled));
            }
            while let Some((id, command)) = self.queue.pop_front() {
                self.outcomes.push_back((id, command, cancelled));
            }
        }

        /// Ends the stop waiting for its answer as timed out, with the attempts made (the
        /// caller knows the robot is stopped by other means, or has given up); returns its id.
        pub fn expire_stop(&mut self) -> Option<u16> {
            let (id, pending) = self.stop.take()?;
            self.outcomes.push_back((
                id,
                Command::Stop,
                CommandOutcome::TimedOut {
                    attempts: pending.attempts,
                },
            ));
            Some(id)
        }

        /// Drops every queued and in-flight command, reporting each as timed out with the
        /// attempts made (for a link that went away). A stop is kept, to go out again as soon
        /// as [`poll_transmit`](Self::poll_transmit) is called.
        pub fn abandon_all(&mut self) {
            if let Some((_, pending)) = self.stop.as_mut() {
                pending.sent_at = None;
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

        /// The next message to send at `now`, if any: the stop while one waits for its
        /// answer (and nothing else), else the command in flight (or the next queued one).
        pub fn poll_transmit(&mut self, now: Millis) -> Option<GroundMessage> {
            match self.stop {
                Some(_) => self.poll_stop(now),
                None => self.poll_queue(now),
            }
        }

        fn poll_stop(&mut self, now: Millis) -> Option<GroundMessage> {
            let (id, pending) = self.stop.as_mut()?;
            if pending.sent_at.is_some() && now < pending.due_at(&self.rtt) {
                return None;
            }
            if pending.attempts > 0 {
                self.retransmissions += 1;
            }
            pending.sent(now);
            Some(GroundMessage::Command {
                id: *id,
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
            if let Some((_, pending)) = &self.stop {
                return Some(pending.due_at(&self.rtt));
            }
            match &self.in_flight {
                Some((_, _, pending)) => Some(pending.due_at(&self.rtt)),
                None if !self.queue.is_empty() => Some(0),
                None => None,
            }
        }

        /// Handles a robot message; acks of the stop or the command in flight complete them.
        pub fn on_message(&mut self, now: Millis, message: &RobotMessage) {
            let RobotMessage::Ack { id, result } = *message else {
                return;
            };
            if let Some((stop, pending)) = self.stop.filter(|(stop, _)| *stop == id) {
                pending.answered(now, &mut self.rtt);
                self.stop = None;
                self.outcomes
                    .push_back((stop, Command::Stop, CommandOutcome::Answered(result)));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::CommandRefusal;

    const REFUSED: AckResult = AckResult::Refused(CommandRefusal::NoMission);

    #[test]
    fn the_deduper_answers_a_repeated_id_with_the_first_answer() {
        let mut deduper = CommandDeduper::new();
        assert_eq!(deduper.answered(1), None);
        deduper.record(1, AckResult::Done);
        deduper.record(2, REFUSED);
        assert_eq!(deduper.answered(1), Some(AckResult::Done));
        assert_eq!(deduper.answered(2), Some(REFUSED));
        assert_eq!(deduper.answered(3), None);
        deduper.clear();
        assert_eq!(deduper.answered(1), None);
        assert_eq!(deduper.answered(2), None);
    }

    #[test]
    fn the_deduper_forgets_the_oldest_answer_beyond_sixteen() {
        let mut deduper = CommandDeduper::new();
        for id in 0..17 {
            deduper.record(id, AckResult::Done);
        }
        assert_eq!(deduper.answered(0), None);
        assert!((1..17).all(|id| deduper.answered(id) == Some(AckResult::Done)));
    }
}

#[cfg(test)]
#[cfg(feature = "alloc")]
mod client_tests {
    extern crate std;

    use std::vec::Vec;

    use super::*;
    use crate::message::{Command, CommandRefusal, GroundMessage, RobotMessage};
    use crate::retry::RetryPolicy;

    const DONE: CommandOutcome = CommandOutcome::Answered(AckResult::Done);
    const RATE: Command = Command::SetTelemetryRate { hz: 20 };

    fn ack(id: u16, result: AckResult) -> RobotMessage {
        RobotMessage::Ack { id, result }
    }

    fn command(id: u16, command: Command) -> Option<GroundMessage> {
        Some(GroundMessage::Command { id, command })
    }

    fn outcomes(client: &mut CommandClient) -> Vec<(u16, Command, CommandOutcome)> {
        core::iter::from_fn(|| client.poll_outcome()).collect()
    }

    /// Two attempts of 250 ms then 500 ms before a command times out.
    fn two_attempts() -> RetryPolicy {
        RetryPolicy {
            max_attempts: 2,
            ..RetryPolicy::default()
        }
    }

    #[test]
    fn commands_get_consecutive_ids_and_go_out_one_at_a_time_in_order() {
        let mut client = CommandClient::new(RetryPolicy::default(), 100);
        assert_eq!(client.poll_timeout(), None);
        assert_eq!(client.submit(Command::Pause), Ok(100));
        assert_eq!(client.submit(RATE), Ok(101));
        // A queued command waits for no timer.
        assert_eq!(client.poll_timeout(), Some(0));
        assert_eq!(client.poll_transmit(0), command(100, Command::Pause));
        assert_eq!(client.poll_transmit(0), None);
        assert_eq!(client.poll_timeout(), Some(250));
        // An ack of an unknown id changes nothing.
        client.on_message(10, &ack(101, AckResult::Done));
        assert_eq!(client.poll_outcome(), None);
        assert_eq!(client.poll_transmit(10), None);
        client.on_message(
            10,
            &RobotMessage::Params(crate::message::ControllerParams {
                k1: 0.0,
                k2: 0.0,
                k3: 0.0,
                v_r: 0.0,
                v_min: 0.0,
                v_max: 0.0,
                omega_min: 0.0,
                omega_max: 0.0,
                d_t: 0.0,
                track_width: 0.0,
                right_wheel_diameter: 0.0,
                left_wheel_diameter: 0.0,
            }),
        );
        client.on_message(20, &ack(100, AckResult::Done));
        assert_eq!(outcomes(&mut client), [(100, Command::Pause, DONE)]);
        assert_eq!(client.poll_transmit(20), command(101, RATE));
        let refused = AckResult::Refused(CommandRefusal::OutOfRange(0));
        client.on_message(30, &ack(101, refused));
        assert_eq!(
            outcomes(&mut client),
            [(101, RATE, CommandOutcome::Answered(refused))]
        );
        assert_eq!(client.poll_transmit(30), None);
        assert_eq!(client.poll_timeout(), None);
        assert_eq!(client.retransmissions(), 0);
        assert_eq!(client.held(), 0);
    }

    #[test]
    fn the_round_trip_of_a_command_sent_once_is_measured() {
        let mut client = CommandClient::new(RetryPolicy::default(), 1);
        assert_eq!(client.srtt_ms(), None);
        client.submit(Command::Pause).unwrap();
        client.poll_transmit(1000);
        client.on_message(1040, &ack(1, AckResult::Done));
        assert_eq!(client.srtt_ms(), Some(40.0));
        // A stop's round trip counts too: 0.875 × 40 + 0.125 × 80 = 45.
        let stop = client.submit(Command::Stop).unwrap();
        client.poll_transmit(2000);
        client.on_message(2080, &ack(stop, AckResult::Done));
        assert_eq!(client.srtt_ms(), Some(45.0));
    }

    #[test]
    fn a_command_is_resent_at_its_timeout_and_times_out_after_the_last_attempt() {
        let mut client = CommandClient::new(two_attempts(), 1);
        client.submit(RATE).unwrap();
        client.submit(Command::Pause).unwrap();
        assert_eq!(client.poll_transmit(0), command(1, RATE));
        assert_eq!(client.poll_transmit(249), None);
        assert_eq!(client.poll_transmit(250), command(1, RATE));
        assert_eq!(client.retransmissions(), 1);
        // The second attempt waits twice as long; then the next command goes out at once.
        assert_eq!(client.poll_timeout(), Some(750));
        assert_eq!(client.poll_transmit(749), None);
        assert_eq!(client.poll_outcome(), None);
        assert_eq!(client.poll_transmit(750), command(2, Command::Pause));
        assert_eq!(
            outcomes(&mut client),
            [(1, RATE, CommandOutcome::TimedOut { attempts: 2 })]
        );
        assert_eq!(client.retransmissions(), 1);
        // An ack of the command that timed out is too late to count.
        client.on_message(760, &ack(1, AckResult::Done));
        assert_eq!(client.poll_outcome(), None);
        assert_eq!(client.held(), 1);
    }

    #[test]
    fn a_stop_is_resent_with_backoff_for_as_long_as_it_is_unanswered() {
        let mut client = CommandClient::new(two_attempts(), 1);
        let stop = client.submit(Command::Stop).unwrap();
        assert_eq!(client.poll_timeout(), Some(0));
        assert_eq!(client.poll_transmit(0), command(stop, Command::Stop));
        assert_eq!(client.retransmissions(), 0);
        assert_eq!(client.poll_timeout(), Some(250));
        assert_eq!(client.poll_transmit(249), None);
        assert_eq!(client.poll_transmit(250), command(stop, Command::Stop));
        // Past the policy's two attempts the stop goes on, at most 2 s apart.
        assert_eq!(client.poll_transmit(750), command(stop, Command::Stop));
        let mut at = 750;
        for _ in 0..20 {
            let due = client.poll_timeout().unwrap();
            assert!(due - at <= 2000);
            at = due;
            assert_eq!(client.poll_transmit(at), command(stop, Command::Stop));
        }
        assert_eq!(client.poll_outcome(), None);
        assert_eq!(client.pending_stop(), Some((stop, 23)));
        assert_eq!(client.expire_stop(), Some(stop));
        assert_eq!(
            outcomes(&mut client),
            [(
                stop,
                Command::Stop,
                CommandOutcome::TimedOut { attempts: 23 }
            )]
        );
        assert_eq!(client.pending_stop(), None);
        assert_eq!(client.poll_timeout(), None);
    }

    #[test]
    fn nothing_goes_out_beside_an_unanswered_stop() {
        let mut client = CommandClient::new(RetryPolicy::default(), 1);
        let stop = client.submit(Command::Stop).unwrap();
        let rate = client.submit(RATE).unwrap();
        assert_eq!(client.poll_transmit(0), command(stop, Command::Stop));
        assert_eq!(client.poll_transmit(0), None);
        // Only the stop's timer counts while it waits.
        assert_eq!(client.poll_timeout(), Some(250));
        assert_eq!(client.poll_transmit(250), command(stop, Command::Stop));
        client.on_message(260, &ack(stop, AckResult::Done));
        assert_eq!(client.poll_transmit(260), command(rate, RATE));
    }

    #[test]
    fn held_counts_the_queue_the_command_in_flight_and_the_stop() {
        let mut client = CommandClient::new(RetryPolicy::default(), 1);
        assert_eq!(client.held(), 0);
        client.submit(RATE).unwrap();
        client.poll_transmit(0);
        assert_eq!(client.held(), 1);
        client.submit(Command::Pause).unwrap();
        client.submit(RATE).unwrap();
        assert_eq!(client.held(), 3);
        client.submit(Command::Stop).unwrap();
        client.submit(Command::Stop).unwrap();
        // The stop cancelled the three; the second stop joined the first.
        assert_eq!(client.held(), 1);
        client.submit(RATE).unwrap();
        assert_eq!(client.held(), 2);
    }

    #[test]
    fn a_full_client_refuses_commands_but_never_a_stop() {
        let mut client = CommandClient::with_capacity(RetryPolicy::default(), 1, 0);
        assert_eq!(client.submit(RATE), Ok(1));
        assert_eq!(
            client.submit(Command::Pause),
            Err(SubmitError::QueueFull { capacity: 1 })
        );
        // A refused command uses no id; a stop is taken however full the client is.
        assert_eq!(client.submit(Command::Stop), Ok(2));
        assert_eq!(client.submit(Command::Stop), Ok(2));
        assert_eq!(client.submit(RATE), Ok(3));
    }

    #[test]
    fn a_stop_cancels_every_command_not_yet_answered() {
        let mut client = CommandClient::new(RetryPolicy::default(), 1);
        client.submit(Command::Start).unwrap();
        client.submit(Command::Pause).unwrap();
        client.submit(Command::Resume).unwrap();
        assert_eq!(client.poll_transmit(0), command(1, Command::Start));
        let stop = client.submit(Command::Stop).unwrap();
        let cancelled = CommandOutcome::Cancelled { by: stop };
        assert_eq!(
            outcomes(&mut client),
            [
                (1, Command::Start, cancelled),
                (2, Command::Pause, cancelled),
                (3, Command::Resume, cancelled)
            ]
        );
        // The robot's late answer to the cancelled start is ignored.
        client.on_message(10, &ack(1, AckResult::Done));
        assert_eq!(client.poll_outcome(), None);
        assert_eq!(client.poll_transmit(10), command(stop, Command::Stop));
        assert_eq!(client.poll_transmit(10), None);
        assert_eq!(client.held(), 1);
    }

    #[test]
    fn a_stop_joining_a_waiting_one_cancels_what_was_queued_between() {
        let mut client = CommandClient::new(RetryPolicy::default(), 1);
        let stop = client.submit(Command::Stop).unwrap();
        assert_eq!(client.poll_transmit(0), command(stop, Command::Stop));
        let start = client.submit(Command::Start).unwrap();
        assert_eq!(client.submit(Command::Stop), Ok(stop));
        assert_eq!(
            outcomes(&mut client),
            [(
                start,
                Command::Start,
                CommandOutcome::Cancelled { by: stop }
            )]
        );
    }

    #[test]
    fn abandon_all_times_out_every_command_but_keeps_the_stop_to_resend_at_once() {
        let mut client = CommandClient::new(RetryPolicy::default(), 1);
        client.submit(RATE).unwrap();
        client.poll_transmit(0);
        client.poll_transmit(250);
        client.abandon_all();
        assert_eq!(
            outcomes(&mut client),
            [(1, RATE, CommandOutcome::TimedOut { attempts: 2 })]
        );
        client.submit(Command::Pause).unwrap();
        let stop = client.submit(Command::Stop).unwrap();
        assert_eq!(client.poll_transmit(300), command(stop, Command::Stop));
        client.abandon_all();
        assert_eq!(
            outcomes(&mut client),
            [(2, Command::Pause, CommandOutcome::Cancelled { by: stop })]
        );
        assert_eq!(client.held(), 1);
        assert_eq!(client.poll_timeout(), Some(0));
        assert_eq!(client.poll_transmit(301), command(stop, Command::Stop));
        assert_eq!(client.pending_stop(), Some((stop, 2)));
    }
}
