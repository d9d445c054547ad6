//! Simulator speed in stepper ticks per second (one core): the event-driven loop the
//! simulator runs, and the tick-by-tick loop a board runs, on the same paths.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use waylink_host::paths;
use waylink_robot::sim::{SimConfig, simulate};

fn sim(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulate");
    for (name, path) in [
        ("rectangle", paths::rectangle()),
        ("trapezoid", paths::trapezoid()),
    ] {
        for tick_by_tick in [false, true] {
            let config = SimConfig {
                tick_by_tick,
                ..SimConfig::default()
            };
            let ticks = simulate(&path, &config).ticks;
            group.throughput(Throughput::Elements(ticks));
            let label = if tick_by_tick {
                format!("{name}, tick by tick")
            } else {
                name.to_string()
            };
            group.bench_function(label, |b| {
                b.iter(|| black_box(simulate(black_box(&path), &config).ticks))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, sim);
criterion_main!(benches);
