//! Frames encoded and decoded per second, for telemetry and mission-chunk frames.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
mod sample;

use sample::telemetry;
use waylink_protocol::*;

fn chunk() -> GroundMessage {
    let points = (0..CHUNK_POINTS)
        .map(|i| Point {
            x: 100.0 + i as f32 * 13.7,
            y: 900.0 - i as f32 * 7.3,
        })
        .collect();
    GroundMessage::MissionChunk {
        mission_id: 0x1234_5678,
        chunk: 3,
        points,
    }
}

fn bench_message<M>(c: &mut Criterion, name: &str, message: M)
where
    M: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut group = c.benchmark_group(name);
    group.throughput(Throughput::Elements(1));
    let mut encoder = FrameEncoder::new();
    let mut buf = [0u8; MAX_FRAME_LEN];
    group.bench_function("encode", |b| {
        b.iter(|| black_box(encoder.encode(black_box(&message), &mut buf).unwrap().len()))
    });
    let frame = encoder.encode(&message, &mut buf).unwrap().to_vec();
    let stream: Vec<u8> = frame
        .iter()
        .copied()
        .cycle()
        .take(frame.len() * 100)
        .collect();
    let mut decoder = FrameDecoder::<M>::new();
    group.throughput(Throughput::Elements(100));
    group.bench_function("decode_x100", |b| {
        b.iter(|| {
            let mut input = black_box(&stream[..]);
            let mut frames = 0;
            while let Some(result) = decoder.decode_next(&mut input) {
                frames += usize::from(result.is_ok());
            }
            black_box(frames)
        })
    });
    group.finish();
}

fn codec(c: &mut Criterion) {
    bench_message(
        c,
        "telemetry_frame",
        telemetry(1_234_567, 0x1234_5678, 123_456),
    );
    bench_message(c, "chunk_frame", chunk());
}

criterion_group!(benches, codec);
criterion_main!(benches);
