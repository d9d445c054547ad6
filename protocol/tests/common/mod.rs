//! Proptest strategies for every protocol message, shared by the integration tests.
#![allow(dead_code)]

pub mod sim;

use proptest::collection::vec;
use proptest::prelude::*;
use waylink_protocol::*;

pub fn coord() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1.0e6f32..1.0e6f32,
        Just(0.0),
        Just(-0.0),
        Just(f32::MAX),
        Just(f32::MIN_POSITIVE)
    ]
}

pub fn point() -> impl Strategy<Value = Point> {
    (coord(), coord()).prop_map(|(x, y)| Point { x, y })
}

pub fn pose() -> impl Strategy<Value = Pose> {
    (coord(), coord(), -3.2f32..3.2).prop_map(|(x, y, theta)| Pose { x, y, theta })
}

pub fn state() -> impl Strategy<Value = MissionState> {
    prop_oneof![
        Just(MissionState::Empty),
        Just(MissionState::Ready),
        Just(MissionState::Running),
        Just(MissionState::Paused),
        Just(MissionState::Completed),
        Just(MissionState::Aborted),
        Just(MissionState::Failsafe),
        Just(MissionState::Stalled),
    ]
}

pub fn params() -> impl Strategy<Value = ControllerParams> {
    vec(coord(), 12).prop_map(|v| ControllerParams {
        k1: v[0],
        k2: v[1],
        k3: v[2],
        v_r: v[3],
        v_min: v[4],
        v_max: v[5],
        omega_min: v[6],
        omega_max: v[7],
        d_t: v[8],
        track_width: v[9],
        right_wheel_diameter: v[10],
        left_wheel_diameter: v[11],
    })
}

pub fn failsafe() -> impl Strategy<Value = FailsafeSetting> {
    (any::<u32>(), any::<bool>()).prop_map(|(timeout_ms, stop)| FailsafeSetting {
        timeout_ms,
        action: if stop {
            FailsafeAction::Stop
        } else {
            FailsafeAction::Continue
        },
    })
}

pub fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::Start),
        Just(Command::Stop),
        Just(Command::Pause),
        Just(Command::Resume),
        pose().prop_map(Command::SetPose),
        params().prop_map(Command::SetParams),
        any::<u16>().prop_map(|hz| Command::SetTelemetryRate { hz }),
        Just(Command::ClearMission),
        Just(Command::ReportParams),
    ]
}

pub fn run_metrics() -> impl Strategy<Value = RunMetrics> {
    (any::<u32>(), vec(any::<f64>(), 4)).prop_map(|(samples, m)| RunMetrics {
        samples,
        avg_cross_track_error_mm: m[0],
        max_cross_track_error_mm: m[1],
        avg_velocity_error_mm_s: m[2],
        avg_measured_velocity_error_mm_s: m[3],
    })
}

pub fn mission_refusal() -> impl Strategy<Value = MissionRefusal> {
    prop_oneof![
        any::<u16>().prop_map(|capacity| MissionRefusal::OverCapacity { capacity }),
        Just(MissionRefusal::TooFew),
        Just(MissionRefusal::Busy),
        Just(MissionRefusal::UnknownMission),
        any::<u16>().prop_map(|first_missing_chunk| MissionRefusal::Incomplete {
            first_missing_chunk
        }),
        any::<u32>().prop_map(|actual| MissionRefusal::CrcMismatch { actual }),
        any::<u16>().prop_map(|index| MissionRefusal::InvalidPoint { index }),
    ]
}

pub fn ground_message() -> impl Strategy<Value = GroundMessage> {
    prop_oneof![
        any::<u8>().prop_map(|protocol_version| GroundMessage::Hello { protocol_version }),
        any::<u32>().prop_map(|time_ms| GroundMessage::Heartbeat { time_ms }),
        (any::<u32>(), any::<u16>(), any::<u32>()).prop_map(|(mission_id, count, crc)| {
            GroundMessage::MissionBegin {
                mission_id,
                count,
                crc,
            }
        }),
        (any::<u32>(), any::<u16>(), vec(point(), 1..=CHUNK_POINTS)).prop_map(
            |(mission_id, chunk, points)| {
                GroundMessage::MissionChunk {
                    mission_id,
                    chunk,
                    points: heapless::Vec::from_slice(&points).unwrap(),
                }
            }
        ),
        any::<u32>().prop_map(|mission_id| GroundMessage::MissionCommit { mission_id }),
        any::<u32>().prop_map(|mission_id| GroundMessage::MissionCancel { mission_id }),
        (any::<u16>(), command()).prop_map(|(id, command)| GroundMessage::Command { id, command }),
    ]
}

pub fn summary() -> impl Strategy<Value = MissionSummary> {
    (any::<u32>(), any::<u16>(), any::<u32>(), state()).prop_map(
        |(mission_id, count, crc, state)| MissionSummary {
            mission_id,
            count,
            crc,
            state,
        },
    )
}

pub fn telemetry() -> impl Strategy<Value = Telemetry> {
    (
        any::<u32>(),
        pose(),
        vec(coord(), 4),
        any::<u16>(),
        any::<u32>(),
        state(),
        any::<i32>(),
        any::<i32>(),
    )
        .prop_map(
            |(time_ms, pose, v, target_index, mission_id, state, steps_right, steps_left)| {
                Telemetry {
                    time_ms,
                    pose,
                    v_cmd: v[0],
                    omega_cmd: v[1],
                    v_meas: v[2],
                    omega_meas: v[3],
                    target_index,
                    mission_id,
                    state,
                    steps_right,
                    steps_left,
                }
            },
        )
}

pub fn event() -> impl Strategy<Value = MissionEvent> {
    prop_oneof![
        (any::<u32>(), any::<u16>(), any::<u32>()).prop_map(|(mission_id, count, crc)| {
            MissionEvent::Accepted {
                mission_id,
                count,
                crc,
            }
        }),
        any::<u32>().prop_map(|mission_id| MissionEvent::Started { mission_id }),
        (any::<u32>(), any::<u16>())
            .prop_map(|(mission_id, index)| MissionEvent::WaypointReached { mission_id, index }),
        (any::<u32>(), run_metrics()).prop_map(|(mission_id, metrics)| MissionEvent::Completed {
            mission_id,
            metrics
        }),
        (any::<u32>(), run_metrics()).prop_map(|(mission_id, metrics)| MissionEvent::Aborted {
            mission_id,
            metrics
        }),
        (any::<u32>(), any::<u32>(), any::<bool>(), run_metrics()).prop_map(
            |(mission_id, silent_ms, stopped, metrics)| MissionEvent::Failsafe {
                mission_id,
                silent_ms,
                stopped,
                metrics,
            }
        ),
        (
            any::<u32>(),
            any::<u16>(),
            coord(),
            any::<u32>(),
            run_metrics()
        )
            .prop_map(|(mission_id, target, distance_mm, stalled_ms, metrics)| {
                MissionEvent::Stalled {
                    mission_id,
                    target,
                    distance_mm,
                    stalled_ms,
                    metrics,
                }
            }),
    ]
}

pub fn ack_result() -> impl Strategy<Value = AckResult> {
    prop_oneof![
        Just(AckResult::Done),
        Just(AckResult::Refused(CommandRefusal::NoMission)),
        state().prop_map(|s| AckResult::Refused(CommandRefusal::WrongState(s))),
        any::<u8>().prop_map(|i| AckResult::Refused(CommandRefusal::OutOfRange(i))),
    ]
}

pub fn robot_message() -> impl Strategy<Value = RobotMessage> {
    prop_oneof![
        (
            any::<u8>(),
            any::<u32>(),
            any::<u16>(),
            summary(),
            params(),
            failsafe()
        )
            .prop_map(
                |(protocol_version, boot_id, waypoint_capacity, mission, params, failsafe)| {
                    RobotMessage::Hello {
                        protocol_version,
                        boot_id,
                        waypoint_capacity,
                        mission,
                        params,
                        failsafe,
                    }
                }
            ),
        (any::<u32>(), any::<u32>(), summary()).prop_map(|(echo_ms, time_ms, mission)| {
            RobotMessage::Heartbeat {
                echo_ms,
                time_ms,
                mission,
            }
        }),
        (any::<u16>(), ack_result()).prop_map(|(id, result)| RobotMessage::Ack { id, result }),
        (any::<u32>(), proptest::option::of(mission_refusal())).prop_map(
            |(mission_id, refusal)| RobotMessage::MissionBeginAck {
                mission_id,
                refusal
            }
        ),
        (any::<u32>(), any::<u16>(), any::<u32>()).prop_map(
            |(mission_id, next_missing, received)| {
                RobotMessage::MissionChunkAck {
                    mission_id,
                    next_missing,
                    received,
                }
            }
        ),
        (any::<u32>(), proptest::option::of(mission_refusal())).prop_map(
            |(mission_id, refusal)| RobotMessage::MissionCommitAck {
                mission_id,
                refusal
            }
        ),
        telemetry().prop_map(RobotMessage::Telemetry),
        event().prop_map(RobotMessage::Event),
        params().prop_map(RobotMessage::Params),
    ]
}

/// Encodes one wire frame.
pub fn wire<M: serde::Serialize>(seq: u8, message: &M) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_LEN];
    let len = encode_frame(PROTOCOL_VERSION, seq, message, &mut out).unwrap();
    out[..len].to_vec()
}

/// Feeds `stream` to a fresh decoder in chunks of `chunk` bytes; returns messages and errors.
pub fn decode_all<M: serde::de::DeserializeOwned>(
    stream: &[u8],
    chunk: usize,
) -> (Vec<Frame<M>>, Vec<FrameError>, LinkCounters) {
    let mut decoder = FrameDecoder::<M>::new();
    let (mut frames, mut errors) = (Vec::new(), Vec::new());
    for mut piece in stream.chunks(chunk) {
        while let Some(result) = decoder.decode_next(&mut piece) {
            match result {
                Ok(frame) => frames.push(frame),
                Err(error) => errors.push(error),
            }
        }
    }
    (frames, errors, *decoder.counters())
}
