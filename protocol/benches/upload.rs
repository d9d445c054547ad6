//! Wire cost of a telemetry frame beside MAVLink v2, and simulated mission-upload time at
//! 115200 baud as a ratio to the wire-time lower bound. Deterministic (seeded simulation):
//! `cargo bench -p waylink-protocol --bench upload`.

#[path = "../tests/common/sim.rs"]
mod sim;

use sim::*;
use waylink_protocol::sim::LinkModel;
mod sample;

use sample::telemetry;
use waylink_protocol::*;

/// MAVLink v2 unsigned frame overhead: STX, len, incompat, compat, seq, sysid, compid,
/// 3-byte msgid, 2-byte CRC.
const MAVLINK2_OVERHEAD: usize = 12;
/// The same telemetry content as MAVLink fixed-width fields: time u32, x/y/θ f32,
/// v_cmd/ω_cmd/v_meas/ω_meas f32, target u16, mission u32, state u8, steps 2× i32.
const MAVLINK2_TELEMETRY_PAYLOAD: usize = 4 + 3 * 4 + 4 * 4 + 2 + 4 + 1 + 2 * 4;

fn main() {
    let mavlink = MAVLINK2_OVERHEAD + MAVLINK2_TELEMETRY_PAYLOAD;
    println!("telemetry frame, wire bytes (MAVLink v2 with the same fields: {mavlink})");
    let mut buf = [0u8; MAX_FRAME_LEN];
    for (label, message) in [
        ("typical (10 s into a run)", telemetry(10_000, 7, 3000)),
        (
            "worst case (large clock, id, steps)",
            telemetry(u32::MAX, u32::MAX, i32::MIN),
        ),
    ] {
        let body = postcard::to_slice(&message, &mut buf).unwrap().len();
        let wire = encode_frame(PROTOCOL_VERSION, 0, &message, &mut buf).unwrap();
        println!(
            "  {label:38} body {body:2} B, framed {wire:2} B, overhead {} B",
            wire - body + 1
        );
    }

    println!(
        "\nupload of 500 waypoints at 115200 baud (11.52 B/ms); bound = 4000 B of coordinates"
    );
    let bound_ms = 500.0 * 8.0 / 11.52;
    for loss in [0.0, 0.1, 0.2] {
        let runs = 50;
        let mut total = 0u64;
        let mut bytes = 0u64;
        let mut retransmissions = 0u64;
        let mut completed = 0;
        for seed in 0..runs {
            let model = LinkModel {
                loss,
                ..LinkModel::default()
            };
            let mut pair = Pair::new(model.clone(), model, seed);
            if let UploadStatus::Completed { elapsed_ms, .. } =
                pair.upload(1, waypoints(500, seed), 120_000)
            {
                completed += 1;
                total += elapsed_ms;
                bytes += pair.bytes_up;
                retransmissions += pair.uploader.retransmissions();
            }
        }
        let mean = total as f64 / completed as f64;
        println!(
            "  loss {:3.0}% both ways: {completed}/{runs} completed, mean {mean:6.0} ms = {:.2}× bound, {:.0} B sent, {:.1} retransmissions",
            loss * 100.0,
            mean / bound_ms,
            bytes as f64 / completed as f64,
            retransmissions as f64 / completed as f64,
        );
    }
}
