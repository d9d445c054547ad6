//! The command client's retransmission timing.

use waylink_protocol::*;

#[test]
fn the_first_command_is_timed_by_the_initial_guess_until_a_round_trip_is_measured() {
    let mut guessing = CommandClient::new(RetryPolicy::default(), 1);
    guessing.submit(Command::Start);
    assert!(guessing.poll_transmit(0).is_some());
    assert_eq!(guessing.poll_timeout(), Some(250));

    let mut measured = CommandClient::new(RetryPolicy::default(), 1);
    // A heartbeat's 8 ms round trip: timeout 8 + 4 × 4 = 24 ms, raised to the 50 ms floor.
    measured.observe_round_trip(8);
    measured.submit(Command::Start);
    assert!(measured.poll_transmit(0).is_some());
    assert_eq!(measured.poll_timeout(), Some(50));
    assert_eq!(measured.poll_transmit(49), None);
    assert!(measured.poll_transmit(50).is_some());
    assert_eq!(measured.retransmissions(), 1);
}
