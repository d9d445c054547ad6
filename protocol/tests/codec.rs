//! Encoder and decoder properties: round trips, resynchronisation, corruption detection.

mod common;

use common::*;
use proptest::collection::vec;
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use waylink_protocol::*;

proptest! {
    #[test]
    fn every_ground_message_round_trips(message in ground_message(), seq in any::<u8>()) {
        let (frames, errors, _) = decode_all::<GroundMessage>(&wire(seq, &message), 64);
        prop_assert!(errors.is_empty());
        prop_assert_eq!(frames, vec![Frame { seq, message }]);
    }

    #[test]
    fn every_robot_message_round_trips(message in robot_message(), seq in any::<u8>()) {
        let (frames, errors, _) = decode_all::<RobotMessage>(&wire(seq, &message), 64);
        prop_assert!(errors.is_empty());
        prop_assert_eq!(frames, vec![Frame { seq, message }]);
    }

    #[test]
    fn every_frame_fits_the_maximum(message in ground_message()) {
        prop_assert!(wire(0, &message).len() <= MAX_FRAME_LEN);
    }

    #[test]
    fn random_bytes_never_panic(bytes in vec(any::<u8>(), 0..2048)) {
        let (_, _, counters) = decode_all::<RobotMessage>(&bytes, 7);
        prop_assert_eq!(counters.bytes, bytes.len() as u64);
    }

    #[test]
    fn garbage_around_frames_loses_no_frame(
        messages in vec(robot_message(), 1..8),
        garbage in vec(vec(1u8..=255, 0..40), 9),
    ) {
        let mut stream = garbage[0].clone();
        for (i, message) in messages.iter().enumerate() {
            // A delimiter ends the garbage, so the frame starts clean.
            stream.push(0);
            stream.extend(wire(i as u8, message));
            stream.extend(&garbage[i + 1]);
        }
        stream.push(0);
        let (frames, _, _) = decode_all::<RobotMessage>(&stream, 13);
        let decoded: Vec<_> = frames.into_iter().map(|f| f.message).collect();
        prop_assert_eq!(decoded, messages);
    }
}

fn sample_stream() -> (Vec<RobotMessage>, Vec<u8>) {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let messages: Vec<RobotMessage> = (0..20)
        .map(|_| robot_message().new_tree(&mut runner).unwrap().current())
        .collect();
    let stream = messages
        .iter()
        .enumerate()
        .flat_map(|(i, m)| wire(i as u8, m))
        .collect();
    (messages, stream)
}

#[test]
fn every_chunk_size_gives_the_same_frames() {
    let (messages, stream) = sample_stream();
    for chunk in 1..=stream.len() {
        let (frames, errors, counters) = decode_all::<RobotMessage>(&stream, chunk);
        assert!(errors.is_empty(), "chunk size {chunk}: {errors:?}");
        let decoded: Vec<_> = frames.into_iter().map(|f| f.message).collect();
        assert_eq!(decoded, messages, "chunk size {chunk}");
        assert_eq!(counters.frames, messages.len() as u64);
    }
}

#[test]
fn every_single_byte_corruption_is_detected() {
    let (messages, _) = sample_stream();
    let mut trials = 0;
    for message in &messages {
        let frame = wire(9, message);
        for at in 0..frame.len() {
            for value in 0..=255u8 {
                if value == frame[at] {
                    continue;
                }
                let mut corrupted = frame.clone();
                corrupted[at] = value;
                // Whatever the corruption did to framing, a following good frame must survive.
                corrupted.push(0);
                corrupted.extend(wire(10, message));
                let (frames, _, _) = decode_all::<RobotMessage>(&corrupted, 32);
                trials += 1;
                assert!(
                    frames.iter().all(|f| f.seq == 10 && &f.message == message),
                    "byte {at} set to {value:#04x} in {frame:02x?} decoded as {frames:?}"
                );
                assert_eq!(
                    frames.len(),
                    1,
                    "byte {at} set to {value:#04x}: good frame lost"
                );
            }
        }
    }
    assert!(trials > 100_000);
}

#[test]
fn truncated_frames_are_rejected_and_the_next_frame_survives() {
    let (messages, _) = sample_stream();
    for message in &messages {
        let frame = wire(1, message);
        for cut in 1..frame.len() - 1 {
            let mut stream = frame[..cut].to_vec();
            stream.push(0);
            stream.extend(wire(2, message));
            let (frames, errors, _) = decode_all::<RobotMessage>(&stream, 5);
            assert_eq!(frames.len(), 1, "cut at {cut}");
            assert_eq!(frames[0].seq, 2);
            assert_eq!(errors.len(), 1, "cut at {cut}: {errors:?}");
        }
    }
}

#[test]
fn oversize_runs_are_discarded_without_buffering() {
    let mut stream = vec![0x55u8; 10 * MAX_FRAME_LEN];
    stream.push(0);
    stream.extend(wire(0, &GroundMessage::Heartbeat { time_ms: 1 }));
    let (frames, errors, counters) = decode_all::<GroundMessage>(&stream, 100);
    assert_eq!(errors, vec![FrameError::Oversize]);
    assert_eq!(counters.oversize, 1);
    assert_eq!(frames.len(), 1);
}

#[test]
fn each_error_kind_is_counted() {
    // 08 01 05 01 e8 07 5e a3 00: no zero inside, so byte 4 (0xe8) is plain data.
    let mut bad_crc = wire(5, &GroundMessage::Heartbeat { time_ms: 1000 });
    bad_crc[4] ^= 0x01;
    let mut other_version = [0u8; MAX_FRAME_LEN];
    let len = encode_frame(
        PROTOCOL_VERSION + 1,
        1,
        &GroundMessage::Heartbeat { time_ms: 1 },
        &mut other_version,
    )
    .unwrap();
    // A valid frame whose body is not a GroundMessage (variant 200 does not exist).
    let mut body = [0u8; MAX_FRAME_LEN];
    let body_len = encode_frame(PROTOCOL_VERSION, 2, &(200u8, 0u8), &mut body).unwrap();
    let stream: Vec<u8> = [
        &bad_crc[..],
        &[0x02, 0x01, 0x00][..],
        &other_version[..len],
        &body[..body_len],
        &[0x05, 0x01, 0x00][..],
    ]
    .concat();
    let (frames, errors, counters) = decode_all::<GroundMessage>(&stream, 3);
    assert!(frames.is_empty());
    assert_eq!(errors.len(), 5, "{errors:?}");
    assert_eq!(counters.crc_errors, 1);
    assert_eq!(counters.too_short, 1);
    assert_eq!(counters.version_errors, 1);
    assert_eq!(counters.body_errors, 1);
    assert_eq!(counters.cobs_errors, 1);
    assert!(matches!(
        errors[2],
        FrameError::Version {
            received: 4,
            expected: 3
        }
    ));
}

#[test]
fn sequence_gaps_count_lost_frames_and_repeats_count_out_of_order() {
    let heartbeat = GroundMessage::Heartbeat { time_ms: 0 };
    let seqs = [250u8, 251, 254, 255, 0, 3, 3, 1, 4];
    let stream: Vec<u8> = seqs.iter().flat_map(|&s| wire(s, &heartbeat)).collect();
    let (frames, _, counters) = decode_all::<GroundMessage>(&stream, 11);
    assert_eq!(frames.len(), seqs.len());
    // Missing: 252, 253, 1, 2 (1 arrives later, out of order).
    assert_eq!(counters.lost, 4);
    assert_eq!(counters.out_of_order, 2);
}

#[test]
fn nan_coordinates_survive_the_wire_for_the_receiver_to_refuse() {
    let points = heapless::Vec::from_slice(&[Point {
        x: f32::NAN,
        y: 1.0,
    }])
    .unwrap();
    let message = GroundMessage::MissionChunk {
        mission_id: 1,
        chunk: 0,
        points,
    };
    let (frames, _, _) = decode_all::<GroundMessage>(&wire(0, &message), 64);
    let GroundMessage::MissionChunk { points, .. } = &frames[0].message else {
        panic!()
    };
    assert!(points[0].x.is_nan());
}
