//! Mission transfer: the uploader and receiver alone, and together through a hostile link.

mod common;

use common::sim::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use waylink_protocol::sim::LinkModel;
use waylink_protocol::*;

fn ground(message: GroundMessage) -> GroundMessage {
    message
}

fn begin(receiver: &mut Receiver, id: u32, points: &[Point], busy: bool) -> Option<MissionRefusal> {
    let message = GroundMessage::MissionBegin {
        mission_id: id,
        count: points.len() as u16,
        crc: mission_crc(points),
    };
    match receiver.on_message(0, &message, busy).reply {
        Some(RobotMessage::MissionBeginAck { refusal, .. }) => refusal,
        other => panic!("unexpected reply {other:?}"),
    }
}

fn send_chunks(
    receiver: &mut Receiver,
    id: u32,
    points: &[Point],
    skip: Option<usize>,
) -> Option<RobotMessage> {
    let mut last = None;
    for (chunk, part) in points.chunks(CHUNK_POINTS).enumerate() {
        if Some(chunk) == skip {
            continue;
        }
        let message = GroundMessage::MissionChunk {
            mission_id: id,
            chunk: chunk as u16,
            points: heapless::Vec::from_slice(part).unwrap(),
        };
        last = receiver.on_message(0, &message, false).reply;
    }
    last
}

fn commit(receiver: &mut Receiver, id: u32) -> (Option<MissionRefusal>, bool) {
    let received = receiver.on_message(0, &GroundMessage::MissionCommit { mission_id: id }, false);
    match received.reply {
        Some(RobotMessage::MissionCommitAck { refusal, .. }) => (refusal, received.switched),
        other => panic!("unexpected reply {other:?}"),
    }
}

#[test]
fn receiver_switches_in_only_a_complete_verified_mission() {
    let mut receiver = Receiver::new(1024, 10_000);
    let old = waypoints(30, 1);
    assert_eq!(begin(&mut receiver, 1, &old, false), None);
    send_chunks(&mut receiver, 1, &old, None);
    assert_eq!(commit(&mut receiver, 1), (None, true));
    assert_eq!(receiver.mission(), &old[..]);

    let new = waypoints(100, 2);
    assert_eq!(begin(&mut receiver, 2, &new, false), None);
    let ack = send_chunks(&mut receiver, 2, &new, Some(2));
    assert_eq!(
        ack,
        Some(RobotMessage::MissionChunkAck {
            mission_id: 2,
            next_missing: 2,
            received: 0b11
        })
    );
    assert_eq!(
        commit(&mut receiver, 2),
        (
            Some(MissionRefusal::Incomplete {
                first_missing_chunk: 2
            }),
            false
        )
    );
    assert_eq!(
        receiver.mission(),
        &old[..],
        "previous mission kept while incomplete"
    );
    send_chunks(&mut receiver, 2, &new, None);
    assert_eq!(commit(&mut receiver, 2), (None, true));
    assert_eq!(receiver.mission(), &new[..]);
    assert_eq!(receiver.mission_id(), 2);
    // A repeated commit is answered again and switches nothing.
    assert_eq!(commit(&mut receiver, 2), (None, false));
}

#[test]
fn receiver_refuses_a_list_whose_crc_differs() {
    let mut receiver = Receiver::new(1024, 10_000);
    let points = waypoints(10, 3);
    let message = GroundMessage::MissionBegin {
        mission_id: 5,
        count: 10,
        crc: mission_crc(&points) ^ 1,
    };
    receiver.on_message(0, &message, false);
    send_chunks(&mut receiver, 5, &points, None);
    let (refusal, switched) = commit(&mut receiver, 5);
    assert_eq!(
        refusal,
        Some(MissionRefusal::CrcMismatch {
            actual: mission_crc(&points)
        })
    );
    assert!(!switched);
    assert!(receiver.mission().is_empty());
}

#[test]
fn receiver_refuses_nan_waypoints_with_their_index() {
    let mut receiver = Receiver::new(1024, 10_000);
    let mut points = waypoints(10, 4);
    points[7].y = f32::NAN;
    begin(&mut receiver, 5, &points, false);
    send_chunks(&mut receiver, 5, &points, None);
    assert_eq!(
        commit(&mut receiver, 5).0,
        Some(MissionRefusal::InvalidPoint { index: 7 })
    );
}

#[test]
fn receiver_refuses_over_capacity_too_few_and_busy() {
    let mut receiver = Receiver::new(100, 10_000);
    assert_eq!(
        begin(&mut receiver, 1, &waypoints(101, 0), false),
        Some(MissionRefusal::OverCapacity { capacity: 100 })
    );
    assert_eq!(
        begin(&mut receiver, 1, &waypoints(1, 0), false),
        Some(MissionRefusal::TooFew)
    );
    assert_eq!(
        begin(&mut receiver, 1, &waypoints(5, 0), true),
        Some(MissionRefusal::Busy)
    );
}

#[test]
fn receiver_capacity_is_bounded_by_its_storage() {
    let receiver = MissionReceiver::<64>::new(1024, 1000);
    assert_eq!(receiver.capacity(), 64);
}

#[test]
fn receiver_drops_a_stalled_upload_after_the_staging_timeout() {
    let mut receiver = Receiver::new(1024, 1000);
    let points = waypoints(10, 5);
    begin(&mut receiver, 9, &points, false);
    receiver.poll(1001);
    send_chunks(&mut receiver, 9, &points, None);
    assert_eq!(
        commit(&mut receiver, 9).0,
        Some(MissionRefusal::UnknownMission)
    );
}

#[test]
fn receiver_ignores_cancelled_uploads_and_non_mission_messages() {
    let mut receiver = Receiver::new(1024, 1000);
    let points = waypoints(10, 6);
    begin(&mut receiver, 9, &points, false);
    assert_eq!(
        receiver
            .on_message(
                0,
                &ground(GroundMessage::MissionCancel { mission_id: 9 }),
                false
            )
            .reply,
        None
    );
    assert_eq!(
        receiver
            .on_message(0, &GroundMessage::Heartbeat { time_ms: 0 }, false)
            .reply,
        None
    );
    assert_eq!(send_chunks(&mut receiver, 9, &points, None), None);
}

#[test]
fn uploader_refuses_what_cannot_fit_before_sending_anything() {
    let mut uploader = MissionUploader::new(UploadConfig::default());
    uploader.start(0, 1, waypoints(2000, 1), 1024);
    assert_eq!(
        uploader.status(),
        UploadStatus::Failed {
            mission_id: 1,
            error: UploadError::OverCapacity {
                count: 2000,
                capacity: 1024
            }
        }
    );
    assert_eq!(uploader.poll_transmit(0), None);
    uploader.start(0, 2, waypoints(1, 1), 1024);
    assert!(matches!(
        uploader.status(),
        UploadStatus::Failed {
            error: UploadError::TooFew { count: 1 },
            ..
        }
    ));
}

#[test]
fn uploader_backs_off_exponentially_and_gives_up_when_nobody_answers() {
    let mut uploader = MissionUploader::new(UploadConfig::default());
    uploader.start(0, 1, waypoints(10, 1), 1024);
    let mut sent_at = Vec::new();
    for now in 0..20_000 {
        while let Some(message) = uploader.poll_transmit(now) {
            assert!(matches!(message, GroundMessage::MissionBegin { .. }));
            sent_at.push(now);
        }
    }
    // 250 ms initial timeout doubling to the 2 s cap, 8 attempts.
    assert_eq!(sent_at, vec![0, 250, 750, 1750, 3750, 5750, 7750, 9750]);
    assert_eq!(
        uploader.status(),
        UploadStatus::Failed {
            mission_id: 1,
            error: UploadError::Timeout {
                stage: "begin",
                attempts: 8
            }
        }
    );
    assert_eq!(uploader.retransmissions(), 7);
}

#[test]
fn a_round_trip_measured_on_the_link_times_the_first_begin() {
    let mut uploader = MissionUploader::new(UploadConfig::default());
    // A heartbeat's 8 ms round trip: timeout 8 + 4 × 4 = 24 ms, raised to the 50 ms floor.
    uploader.observe_round_trip(8);
    uploader.start(0, 1, waypoints(10, 1), 1024);
    assert!(matches!(
        uploader.poll_transmit(0),
        Some(GroundMessage::MissionBegin { .. })
    ));
    assert_eq!(uploader.poll_timeout(), Some(50));
    assert_eq!(uploader.poll_transmit(49), None);
    assert!(matches!(
        uploader.poll_transmit(50),
        Some(GroundMessage::MissionBegin { .. })
    ));
}

#[test]
fn uploader_keeps_no_more_than_the_window_in_flight() {
    let mut uploader = MissionUploader::new(UploadConfig::default());
    uploader.start(0, 1, waypoints(500, 1), 1024);
    assert!(uploader.poll_transmit(0).is_some());
    uploader.on_message(
        1,
        &RobotMessage::MissionBeginAck {
            mission_id: 1,
            refusal: None,
        },
    );
    let chunks = std::iter::from_fn(|| uploader.poll_transmit(1)).count();
    assert_eq!(chunks, 8);
}

fn chunk_ack(next_missing: u16) -> RobotMessage {
    RobotMessage::MissionChunkAck {
        mission_id: 1,
        next_missing,
        received: 0,
    }
}

#[test]
fn a_lost_last_chunk_is_named_by_the_commit_and_resent_at_once() {
    let mut uploader = MissionUploader::new(UploadConfig::default());
    uploader.start(0, 1, waypoints(5 * CHUNK_POINTS, 1), 1024);
    assert!(uploader.poll_transmit(0).is_some());
    uploader.on_message(
        1,
        &RobotMessage::MissionBeginAck {
            mission_id: 1,
            refusal: None,
        },
    );
    let sent: Vec<GroundMessage> = std::iter::from_fn(|| uploader.poll_transmit(1)).collect();
    let chunks: Vec<u16> = sent
        .iter()
        .filter_map(|message| match message {
            GroundMessage::MissionChunk { chunk, .. } => Some(*chunk),
            _ => None,
        })
        .collect();
    assert_eq!(chunks, [0, 1, 2, 3, 4]);
    assert_eq!(
        sent.last(),
        Some(&GroundMessage::MissionCommit { mission_id: 1 }),
        "the commit follows the last chunk"
    );
    // A paced wire: one acknowledgement every 20 ms, the first 20 ms after sending; the last
    // chunk is lost, and the commit behind it is answered 2 ms after chunk 4 would have been.
    for (i, at) in [21, 41, 61, 81].into_iter().enumerate() {
        uploader.on_message(at, &chunk_ack(i as u16 + 1));
        assert_eq!(uploader.poll_transmit(at), None);
    }
    let incomplete = RobotMessage::MissionCommitAck {
        mission_id: 1,
        refusal: Some(MissionRefusal::Incomplete {
            first_missing_chunk: 4,
        }),
    };
    uploader.on_message(103, &incomplete);
    // Resent at once (a timer after the last progress waited until 141 before).
    assert!(matches!(
        uploader.poll_transmit(103),
        Some(GroundMessage::MissionChunk { chunk: 4, .. })
    ));
    assert_eq!(uploader.poll_transmit(103), None);
    uploader.on_message(123, &chunk_ack(5));
    assert_eq!(
        uploader.poll_transmit(123),
        Some(GroundMessage::MissionCommit { mission_id: 1 })
    );
    assert_eq!(uploader.retransmissions(), 2);
}

#[test]
fn uploader_reports_a_refusal() {
    let mut uploader = MissionUploader::new(UploadConfig::default());
    uploader.start(0, 1, waypoints(5, 1), 1024);
    uploader.poll_transmit(0);
    uploader.on_message(
        3,
        &RobotMessage::MissionBeginAck {
            mission_id: 1,
            refusal: Some(MissionRefusal::Busy),
        },
    );
    assert_eq!(
        uploader.status(),
        UploadStatus::Failed {
            mission_id: 1,
            error: UploadError::Refused(MissionRefusal::Busy)
        }
    );
}

#[test]
fn uploader_cancel_tells_the_robot() {
    let mut uploader = MissionUploader::new(UploadConfig::default());
    uploader.start(0, 4, waypoints(5, 1), 1024);
    uploader.poll_transmit(0);
    uploader.cancel();
    assert_eq!(
        uploader.poll_transmit(1),
        Some(GroundMessage::MissionCancel { mission_id: 4 })
    );
    assert_eq!(uploader.poll_transmit(2), None);
    assert!(matches!(
        uploader.status(),
        UploadStatus::Failed {
            error: UploadError::Cancelled,
            ..
        }
    ));
}

#[test]
fn clean_link_upload_is_near_the_wire_time_bound() {
    let mut pair = Pair::new(LinkModel::default(), LinkModel::default(), 1);
    let points = waypoints(500, 7);
    let status = pair.upload(1, points.clone(), 60_000);
    let UploadStatus::Completed { elapsed_ms, .. } = status else {
        panic!("{status:?}")
    };
    assert_eq!(pair.receiver.mission(), &points[..]);
    // Lower bound: the waypoints' own 8 bytes each at 11.52 bytes/ms is 347 ms.
    let bound = 500.0 * 8.0 / 11.52;
    let ratio = elapsed_ms as f64 / bound;
    assert!(
        ratio < 1.5,
        "upload took {elapsed_ms} ms, {ratio:.2}× the bound"
    );
    assert_eq!(pair.uploader.retransmissions(), 0);
}

#[test]
fn uploads_through_a_hostile_link_are_exact_or_fail_with_a_reason() {
    let (mut completed, mut failed) = (0, 0);
    for seed in 0..300u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut model = || LinkModel {
            loss: rng.random_range(0.0..0.3),
            corrupt_byte: rng.random_range(0.0..0.003),
            duplicate: rng.random_range(0.0..0.1),
            latency_ms: rng.random_range(0..40),
            jitter_ms: rng.random_range(0..30),
            ..LinkModel::default()
        };
        let (up, down) = (model(), model());
        let (up_model, down_model) = (up.clone(), down.clone());
        let count = rng.random_range(2..700);
        let mut pair = Pair::new(up, down, seed);
        // The robot already holds a mission: it must keep it unless the new one is complete.
        let previous = waypoints(20, seed + 1000);
        let mut setup = Pair::new(LinkModel::default(), LinkModel::default(), seed);
        assert!(matches!(
            setup.upload(1, previous.clone(), 10_000),
            UploadStatus::Completed { .. }
        ));
        pair.receiver = setup.receiver;

        let points = waypoints(count, seed);
        let status = pair.upload(2, points.clone(), 300_000);
        pair.drain(3000);
        let held = pair.receiver.mission();
        match status {
            UploadStatus::Completed { mission_id: 2, .. } => {
                completed += 1;
                assert_eq!(held, &points[..], "seed {seed}");
                assert_eq!(pair.receiver.mission_id(), 2);
            }
            UploadStatus::Failed { error, .. } => {
                failed += 1;
                assert!(
                    matches!(error, UploadError::Timeout { .. }),
                    "seed {seed}: {error}"
                );
                assert!(
                    held == &previous[..] || held == &points[..],
                    "seed {seed}: partial mission"
                );
            }
            other => panic!("seed {seed}: upload did not finish: {other:?}"),
        }
        assert!(
            pair.switches <= 1,
            "seed {seed}: mission switched {} times",
            pair.switches
        );
        // Chance that a full chunk frame (~208 bytes) is lost or corrupted.
        let chunk_loss = |m: &LinkModel| 1.0 - (1.0 - m.loss) * (1.0 - m.corrupt_byte).powi(208);
        if chunk_loss(&up_model) < 0.1 && chunk_loss(&down_model) < 0.1 {
            assert!(
                matches!(status, UploadStatus::Completed { .. }),
                "seed {seed}: {status:?} at low loss"
            );
        }
    }
    assert!(completed > 270, "{completed} completed, {failed} failed");
}

mod sim_link {
    use waylink_protocol::sim::{LinkModel, SimLink};

    fn run(model: LinkModel, frames: usize) -> SimLink {
        let mut link = SimLink::new(model, 42);
        for i in 0..frames {
            link.send(i as u64 * 10, &[0x55; 50]);
        }
        link
    }

    /// Within 5 standard deviations of the binomial expectation.
    fn within(count: u64, trials: u64, p: f64) -> bool {
        let mean = trials as f64 * p;
        let sd = (trials as f64 * p * (1.0 - p)).sqrt();
        (count as f64 - mean).abs() <= 5.0 * sd
    }

    #[test]
    fn faults_are_injected_at_the_configured_rates() {
        let link = run(
            LinkModel {
                loss: 0.2,
                duplicate: 0.1,
                corrupt_byte: 0.01,
                ..LinkModel::default()
            },
            20_000,
        );
        let stats = link.stats();
        assert!(within(stats.lost, 20_000, 0.2), "{stats:?}");
        let kept = 20_000 - stats.lost;
        assert!(within(stats.duplicated, kept, 0.1), "{stats:?}");
        let bytes = (kept + stats.duplicated) * 50;
        assert!(within(stats.corrupted_bytes, bytes, 0.01), "{stats:?}");
    }

    #[test]
    fn the_same_seed_gives_the_same_faults() {
        let model = LinkModel {
            loss: 0.3,
            jitter_ms: 20,
            ..LinkModel::default()
        };
        let (mut a, mut b) = (run(model.clone(), 1000), run(model, 1000));
        assert_eq!(a.stats(), b.stats());
        let drain =
            |l: &mut SimLink| std::iter::from_fn(|| l.receive(u64::MAX)).collect::<Vec<_>>();
        assert_eq!(drain(&mut a), drain(&mut b));
    }

    #[test]
    fn outages_silence_the_link_exactly_in_their_window() {
        let link = run(
            LinkModel {
                outages: vec![(1000, 2000)],
                ..LinkModel::default()
            },
            500,
        );
        assert_eq!(link.stats().blacked_out, 100);
        assert_eq!(link.stats().lost, 0);
    }

    #[test]
    fn pacing_and_latency_set_the_arrival_time() {
        // 50 bytes at 115200 baud take 4.34 ms; two back to back end at 8.68 ms; +20 ms latency.
        let mut link = SimLink::new(
            LinkModel {
                latency_ms: 20,
                ..LinkModel::default()
            },
            1,
        );
        link.send(0, &[1; 50]);
        link.send(0, &[2; 50]);
        assert_eq!(link.next_arrival(), Some(25));
        assert_eq!(link.receive(24), None);
        assert_eq!(link.receive(25).unwrap()[0], 1);
        assert_eq!(link.receive(28), None);
        assert_eq!(link.receive(29).unwrap()[0], 2);
    }
}
