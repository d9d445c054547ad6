//! The command client's retransmission timing.

use waylink_protocol::*;

#[test]
fn the_first_command_is_timed_by_the_initial_guess_until_a_round_trip_is_measured() {
    let mut guessing = CommandClient::new(RetryPolicy::default(), 1);
    guessing.submit(Command::Start).unwrap();
    assert!(guessing.poll_transmit(0).is_some());
    assert_eq!(guessing.poll_timeout(), Some(250));

    let mut measured = CommandClient::new(RetryPolicy::default(), 1);
    // A heartbeat's 8 ms round trip: timeout 8 + 4 × 4 = 24 ms, raised to the 50 ms floor.
    measured.observe_round_trip(8);
    measured.submit(Command::Start).unwrap();
    assert!(measured.poll_transmit(0).is_some());
    assert_eq!(measured.poll_timeout(), Some(50));
    assert_eq!(measured.poll_transmit(49), None);
    assert!(measured.poll_transmit(50).is_some());
    assert_eq!(measured.retransmissions(), 1);
}

#[test]
fn a_stop_goes_out_at_once_ahead_of_unacknowledged_commands() {
    let mut client = CommandClient::new(RetryPolicy::default(), 1);
    for _ in 0..4 {
        client.submit(Command::SetTelemetryRate { hz: 10 }).unwrap();
    }
    assert!(client.poll_transmit(0).is_some());
    let stop = client.submit(Command::Stop).unwrap();
    let sent = client.poll_transmit(1);
    assert_eq!(
        sent,
        Some(GroundMessage::Command {
            id: stop,
            command: Command::Stop
        })
    );
}

fn ack(id: u16) -> RobotMessage {
    RobotMessage::Ack {
        id,
        result: AckResult::Done,
    }
}

#[test]
fn a_stop_cancels_the_command_in_flight_and_nothing_else_goes_out_until_it_is_answered() {
    let mut client = CommandClient::new(RetryPolicy::default(), 1);
    let rate = client.submit(Command::SetTelemetryRate { hz: 10 }).unwrap();
    assert!(client.poll_transmit(0).is_some());
    let stop = client.submit(Command::Stop).unwrap();
    assert_eq!(
        client.poll_outcome(),
        Some((
            Command::SetTelemetryRate { hz: 10 },
            CommandOutcome::Cancelled { by: stop }
        ))
        .map(|(command, outcome)| (rate, command, outcome))
    );
    assert!(client.poll_transmit(100).is_some());
    let pause = client.submit(Command::Pause).unwrap();
    assert_eq!(client.poll_transmit(101), None);
    // Only the stop is due: at 100 + 250 ms.
    assert_eq!(client.poll_timeout(), Some(350));
    let resent = client.poll_transmit(350);
    assert!(
        matches!(resent, Some(GroundMessage::Command { id, command: Command::Stop }) if id == stop)
    );
    // The robot's late answer to the cancelled command changes nothing.
    client.on_message(355, &ack(rate));
    assert_eq!(client.poll_outcome(), None);
    client.on_message(360, &ack(stop));
    assert_eq!(
        client.poll_outcome(),
        Some((
            stop,
            Command::Stop,
            CommandOutcome::Answered(AckResult::Done)
        ))
    );
    let sent = client.poll_transmit(360);
    assert!(matches!(sent, Some(GroundMessage::Command { id, .. }) if id == pause));
}

#[test]
fn a_stop_behind_a_full_queue_of_unanswered_commands_is_taken_and_cancels_them_all() {
    // The robot of issue 28: it sends telemetry but answers nothing; 8 pauses wait.
    let mut client = CommandClient::new(RetryPolicy::default(), 1);
    let pauses: Vec<u16> = (0..COMMAND_QUEUE_CAPACITY)
        .map(|_| client.submit(Command::Pause).unwrap())
        .collect();
    assert!(client.poll_transmit(0).is_some());
    assert_eq!(
        client.submit(Command::Pause),
        Err(SubmitError::QueueFull {
            capacity: COMMAND_QUEUE_CAPACITY
        })
    );
    let stop = client.submit(Command::Stop).unwrap();
    let cancelled: Vec<_> = std::iter::from_fn(|| client.poll_outcome()).collect();
    let expected: Vec<_> = pauses
        .iter()
        .map(|&id| (id, Command::Pause, CommandOutcome::Cancelled { by: stop }))
        .collect();
    assert_eq!(cancelled, expected);
    assert_eq!(
        client.poll_transmit(1),
        Some(GroundMessage::Command {
            id: stop,
            command: Command::Stop
        })
    );
    assert_eq!(client.poll_transmit(1), None);
    assert_eq!(client.held(), 1);
}

#[test]
fn stops_submitted_while_one_is_on_its_way_join_it() {
    let mut client = CommandClient::new(RetryPolicy::default(), 1);
    let first = client.submit(Command::Stop).unwrap();
    assert!(client.poll_transmit(0).is_some());
    assert_eq!(client.submit(Command::Stop), Ok(first));
    assert_eq!(client.poll_transmit(1), None);
    client.on_message(5, &ack(first));
    let done = CommandOutcome::Answered(AckResult::Done);
    assert_eq!(client.poll_outcome(), Some((first, Command::Stop, done)));
    assert_eq!(client.poll_outcome(), None);
}

#[test]
fn the_queue_is_bounded_and_refuses_with_its_capacity_but_never_a_stop() {
    let mut client = CommandClient::with_capacity(RetryPolicy::default(), 1, 3);
    for _ in 0..3 {
        client.submit(Command::Pause).unwrap();
    }
    assert_eq!(
        client.submit(Command::Resume),
        Err(SubmitError::QueueFull { capacity: 3 })
    );
    assert_eq!(client.held(), 3);
    assert!(client.submit(Command::Stop).is_ok());
    assert_eq!(client.held(), 1);
}
