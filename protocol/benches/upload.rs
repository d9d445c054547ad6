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
    // The last row as in the daemon, where the heartbeats have measured a small frame's round
    // trip before the upload (4 ms: a begin's on the clean link), so a lost begin waits
    // for the measured timeout rather than the 250 ms guess.
    for (loss, heartbeat_rtt) in [(0.0, None), (0.1, None), (0.2, None), (0.2, Some(4))] {
        let runs = 50;
        let mut total = 0u64;
        let mut bytes = 0u64;
        let mut retransmissions = 0u64;
        let mut completed = 0;
        // Milliseconds to the first chunk (the begin's round trip), from it to the last
        // acknowledgement, and from there to the end; the idle wire among the chunks; commits.
        let (mut begin, mut chunks, mut end, mut idle, mut commits) = (0, 0, 0, 0, 0);
        for seed in 0..runs {
            let model = LinkModel {
                loss,
                ..LinkModel::default()
            };
            let mut pair = Pair::new(model.clone(), model, seed);
            if let Some(rtt) = heartbeat_rtt {
                pair.uploader.observe_round_trip(rtt);
            }
            let started = pair.now;
            if let UploadStatus::Completed { elapsed_ms, .. } =
                pair.upload(1, waypoints(500, seed), 120_000)
            {
                completed += 1;
                total += elapsed_ms;
                bytes += pair.bytes_up;
                retransmissions += pair.uploader.retransmissions();
                let finished = started + elapsed_ms;
                let timeline = pair.timeline;
                let first = timeline.first_chunk.unwrap_or(finished);
                let acked = timeline.all_acked.unwrap_or(finished).min(finished);
                begin += first - started;
                chunks += acked - first;
                end += finished - acked;
                idle += timeline.idle_wire;
                commits += timeline.commits;
            }
        }
        let n = completed as f64;
        let mean = total as f64 / n;
        println!(
            "  loss {:3.0}% both ways{}: {completed}/{runs} completed, mean {mean:6.0} ms = {:.2}× bound, {:.0} B sent, {:.1} retransmissions",
            loss * 100.0,
            if heartbeat_rtt.is_some() {
                ", heartbeat round trip known"
            } else {
                ""
            },
            mean / bound_ms,
            bytes as f64 / n,
            retransmissions as f64 / n,
        );
        println!(
            "    begin {:.0} ms, chunks {:.0} ms (wire idle {:.0} ms), last ack to end {:.0} ms; {:.2} commits",
            begin as f64 / n,
            chunks as f64 / n,
            idle as f64 / n,
            end as f64 / n,
            commits as f64 / n,
        );
    }
}
