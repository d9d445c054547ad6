//! Golden vectors: the worked examples of `docs/PROTOCOL.md`, byte for byte.

use waylink_protocol::*;

/// The three documented examples, with their sequence numbers.
fn examples() -> (GroundMessage, RobotMessage, GroundMessage) {
    let heartbeat = GroundMessage::Heartbeat { time_ms: 1000 };
    let telemetry = RobotMessage::Telemetry(Telemetry {
        time_ms: 12_345,
        pose: Pose {
            x: 200.0,
            y: 200.0,
            theta: 0.0,
        },
        v_cmd: 40.0,
        omega_cmd: -0.75,
        v_meas: 39.0,
        omega_meas: 0.0,
        target_index: 1,
        mission_id: 7,
        state: MissionState::Running,
        steps_right: 300,
        steps_left: -2,
    });
    let points = [(200.0, 200.0), (600.0, 200.0), (600.0, 500.0)]
        .into_iter()
        .map(|(x, y)| Point { x, y })
        .collect();
    let chunk = GroundMessage::MissionChunk {
        mission_id: 7,
        chunk: 0,
        points,
    };
    (heartbeat, telemetry, chunk)
}

const HEARTBEAT: &[u8] = &[0x08, 0x03, 0x05, 0x01, 0xe8, 0x07, 0xd6, 0xb5, 0x00];

const TELEMETRY: &[u8] = &[
    0x06, 0x03, 0x2a, 0x06, 0xb9, 0x60, 0x01, 0x03, 0x48, 0x43, 0x01, 0x03, 0x48, 0x43, 0x01, 0x01,
    0x01, 0x01, 0x01, 0x03, 0x20, 0x42, 0x01, 0x03, 0x40, 0xbf, 0x01, 0x03, 0x1c, 0x42, 0x01, 0x01,
    0x01, 0x09, 0x01, 0x07, 0x02, 0xd8, 0x04, 0x03, 0xa2, 0xea, 0x00,
];

const CHUNK: &[u8] = &[
    0x05, 0x03, 0x03, 0x03, 0x07, 0x02, 0x03, 0x01, 0x03, 0x48, 0x43, 0x01, 0x03, 0x48, 0x43, 0x01,
    0x03, 0x16, 0x44, 0x01, 0x03, 0x48, 0x43, 0x01, 0x03, 0x16, 0x44, 0x01, 0x05, 0xfa, 0x43, 0x87,
    0x97, 0x00,
];

fn encode<M: serde::Serialize>(seq: u8, message: &M) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_LEN];
    let len = encode_frame(PROTOCOL_VERSION, seq, message, &mut out).unwrap();
    out[..len].to_vec()
}

fn decode<M: serde::de::DeserializeOwned>(mut bytes: &[u8]) -> Frame<M> {
    let mut decoder = FrameDecoder::<M>::new();
    let frame = decoder.decode_next(&mut bytes).unwrap().unwrap();
    assert!(bytes.is_empty());
    frame
}

#[test]
fn heartbeat_encodes_to_documented_bytes_and_back() {
    let (heartbeat, _, _) = examples();
    assert_eq!(encode(5, &heartbeat), HEARTBEAT);
    let frame = decode::<GroundMessage>(HEARTBEAT);
    assert_eq!((frame.seq, frame.message), (5, heartbeat));
}

#[test]
fn telemetry_encodes_to_documented_bytes_and_back() {
    let (_, telemetry, _) = examples();
    assert_eq!(encode(42, &telemetry), TELEMETRY);
    let frame = decode::<RobotMessage>(TELEMETRY);
    assert_eq!((frame.seq, frame.message), (42, telemetry));
}

#[test]
fn mission_chunk_encodes_to_documented_bytes_and_back() {
    let (_, _, chunk) = examples();
    assert_eq!(encode(3, &chunk), CHUNK);
    let frame = decode::<GroundMessage>(CHUNK);
    assert_eq!((frame.seq, frame.message), (3, chunk));
}

#[test]
fn documented_crcs_and_catalogue_check_values() {
    // CRC-16/IBM-SDLC's catalogue check value over "123456789".
    assert_eq!(frame::frame_crc(b"123456789"), 0x906e);
    // The heartbeat example's trailer: CRC over 03 05 01 e8 07, sent little-endian (d6 b5).
    assert_eq!(frame::frame_crc(&[0x03, 0x05, 0x01, 0xe8, 0x07]), 0xb5d6);
    // CRC-32/ISO-HDLC's check value, and the mission CRC of the paper's rectangle.
    let rectangle: Vec<Point> = [
        (200.0, 200.0),
        (600.0, 200.0),
        (600.0, 500.0),
        (200.0, 500.0),
        (200.0, 200.0),
    ]
    .into_iter()
    .map(|(x, y)| Point { x, y })
    .collect();
    assert_eq!(mission_crc(&rectangle), RECTANGLE_CRC);
}

const RECTANGLE_CRC: u32 = 0x37ab_c494;
