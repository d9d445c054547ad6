//! Fleet bench: DAEMONS `waylinkd` with ROBOTS emulated robots each, all on one local
//! mosquitto as VDA 5050 vehicles, and a fleet master that counts what arrives. Not part of the
//! test run:
//!
//! ```sh
//! cargo run --release -p waylink-e2e --bin fleet_bench -- [DAEMONS] [ROBOTS] [SECONDS]   # 4 50 20
//! ```
//!
//! Reports the visualization and state rates the master receives (per vehicle), the order →
//! driving latency (the master publishes an order; the first state of that order with
//! `driving` true arrives), and the CPU time and memory of every daemon and of the broker from
//! `/proc`, over a window of SECONDS.

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rumqttc::QoS;
use serde_json::{Value, json};
use waylink_e2e::broker::{Broker, Heard, listen};
use waylink_e2e::{Daemon, DaemonOptions, TempDir, memory_mib, wait_until};

#[derive(Default)]
struct Counts {
    visualization: HashMap<String, u64>,
    state: HashMap<String, u64>,
    online: HashMap<String, bool>,
    positioned: HashMap<String, bool>,
    sent: HashMap<String, Instant>,
    driving: HashMap<String, Duration>,
}

/// CPU time of a process so far (user + system), from `/proc/PID/stat`.
fn cpu_time(pid: u32) -> Duration {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // The fields after the command name (which may hold spaces) start after the last ')'.
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map_or("", |(_, rest)| rest)
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0)
    };
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name and state.
    let hz = 100; // USER_HZ on Linux
    Duration::from_millis((ticks(11) + ticks(12)) * 1000 / hz)
}

fn start_daemon(dir: &Path, broker: &str, index: usize, robots: usize) -> Daemon {
    let robots: Vec<String> = (0..robots)
        .map(|robot| format!("d{index}r{robot}=emulator:"))
        .collect();
    let options = DaemonOptions {
        mqtt: Some(broker),
        log_level: "warn",
        ready_within: Duration::from_secs(60),
        ..DaemonOptions::default()
    };
    Daemon::start_with(dir, &robots, options)
}

fn order(serial: &str) -> Value {
    let node = |id: &str, sequence: u32, x: f64| {
        json!({"nodeId": id, "sequenceId": sequence, "released": true, "actions": [],
               "nodePosition": {"x": x, "y": 0.2, "mapId": "arena"}})
    };
    json!({
        "headerId": 1, "timestamp": "2026-12-15T10:00:00.00Z", "version": "2.1.0",
        "manufacturer": "waylink", "serialNumber": serial,
        "orderId": format!("{serial}-bench"), "orderUpdateId": 0,
        "nodes": [node("a", 0, 0.2), node("b", 2, 0.3)],
        "edges": [{"edgeId": "ab", "sequenceId": 1, "released": true,
                   "startNodeId": "a", "endNodeId": "b", "actions": []}]
    })
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let index = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[index]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg =
        |i: usize, default: usize| args.get(i).and_then(|v| v.parse().ok()).unwrap_or(default);
    let (daemons, robots, seconds) = (arg(1, 4), arg(2, 50), arg(3, 20));
    assert!(
        (1..=16).contains(&daemons) && (1..=200).contains(&robots) && (5..=600).contains(&seconds),
        "fleet_bench: DAEMONS 1 to 16, ROBOTS 1 to 200, SECONDS 5 to 600"
    );
    let Some(broker) = Broker::start("fleet-bench") else {
        std::process::exit(1);
    };
    let counts = Arc::new(Mutex::new(Counts::default()));
    let record = counts.clone();
    let client = listen(
        "bench-master",
        broker.port(),
        1 << 20,
        1024,
        "uagv/v2/waylink/+/+",
        QoS::AtMostOnce,
        move |heard| {
            let Heard::Message(publish) = heard else {
                return;
            };
            let parts: Vec<&str> = publish.topic.split('/').collect();
            let serial = parts[3].to_string();
            let mut counts = record.lock().unwrap();
            match parts[4] {
                "visualization" => *counts.visualization.entry(serial).or_default() += 1,
                "connection" => {
                    let online = publish.payload.windows(6).any(|w| w == b"ONLINE");
                    counts.online.insert(serial, online);
                }
                "state" => {
                    *counts.state.entry(serial.clone()).or_default() += 1;
                    let Ok(state) = serde_json::from_slice::<Value>(&publish.payload) else {
                        return;
                    };
                    if state["agvPosition"]["positionInitialized"] == true {
                        counts.positioned.insert(serial.clone(), true);
                    }
                    if state["driving"] == true
                        && state["orderId"] == format!("{serial}-bench").as_str()
                        && !counts.driving.contains_key(&serial)
                        && let Some(sent) = counts.sent.get(&serial).copied()
                    {
                        counts.driving.insert(serial, sent.elapsed());
                    }
                }
                _ => {}
            }
        },
    );
    let dirs: Vec<TempDir> = (0..daemons)
        .map(|i| TempDir::new(&format!("fleet-bench-{i}")))
        .collect();
    let started = Instant::now();
    let running: Vec<Daemon> = dirs
        .iter()
        .enumerate()
        .map(|(i, dir)| start_daemon(&dir.0, &broker.url(), i, robots))
        .collect();
    let vehicles = daemons * robots;
    wait_until(
        Duration::from_secs(120),
        "every vehicle online and positioned",
        || {
            let counts = counts.lock().unwrap();
            (counts.online.values().filter(|o| **o).count() == vehicles
                && counts.positioned.len() == vehicles)
                .then_some(())
        },
    );
    eprintln!(
        "{vehicles} vehicles online in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    std::thread::sleep(Duration::from_secs(2));
    let broker_pid = broker.pid().expect("the broker runs");
    let pids: Vec<u32> = running.iter().map(|d| d.process.0.id()).collect();
    let cpu_before: Vec<Duration> = pids.iter().map(|p| cpu_time(*p)).collect();
    let broker_before = cpu_time(broker_pid);
    let (vis_before, state_before) = {
        let counts = counts.lock().unwrap();
        (
            counts.visualization.values().sum::<u64>(),
            counts.state.values().sum::<u64>(),
        )
    };
    let window = Instant::now();
    // Orders spread over the first half of the window, in the daemons' turn.
    let serials: Vec<String> = (0..robots)
        .flat_map(|r| (0..daemons).map(move |d| format!("d{d}r{r}")))
        .collect();
    let gap = Duration::from_secs(seconds as u64) / 2 / vehicles as u32;
    for (i, serial) in serials.iter().enumerate() {
        let due = window + gap * i as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        counts
            .lock()
            .unwrap()
            .sent
            .insert(serial.clone(), Instant::now());
        client
            .publish(
                format!("uagv/v2/waylink/{serial}/order"),
                QoS::AtMostOnce,
                false,
                order(serial).to_string(),
            )
            .unwrap();
    }
    let end = window + Duration::from_secs(seconds as u64);
    if let Some(wait) = end.checked_duration_since(Instant::now()) {
        std::thread::sleep(wait);
    }
    let elapsed = window.elapsed().as_secs_f64();
    let cpu: Vec<f64> = pids
        .iter()
        .zip(&cpu_before)
        .map(|(pid, before)| (cpu_time(*pid) - *before).as_secs_f64() * 1000.0 / elapsed)
        .collect();
    let broker_cpu = (cpu_time(broker_pid) - broker_before).as_secs_f64() * 1000.0 / elapsed;
    let memory: Vec<(f64, f64)> = pids.iter().map(|pid| memory_mib(*pid)).collect();
    let broker_memory = memory_mib(broker_pid);
    let counts = counts.lock().unwrap();
    let vis = (counts.visualization.values().sum::<u64>() - vis_before) as f64 / elapsed;
    let states = (counts.state.values().sum::<u64>() - state_before) as f64 / elapsed;
    let mut latencies: Vec<Duration> = counts.driving.values().copied().collect();
    latencies.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1000.0;
    println!(
        "fleet bench: {daemons} daemons × {robots} robots = {vehicles} vehicles, {elapsed:.1} s window"
    );
    println!(
        "visualization: {vis:.0} messages/s received, {:.2} per vehicle per s",
        vis / vehicles as f64
    );
    println!(
        "state: {states:.0} messages/s received, {:.2} per vehicle per s",
        states / vehicles as f64
    );
    println!(
        "order → driving: {} of {vehicles} orders, p50 {:.0} ms, p99 {:.0} ms, max {:.0} ms",
        latencies.len(),
        ms(percentile(&latencies, 0.5)),
        ms(percentile(&latencies, 0.99)),
        ms(latencies.last().copied().unwrap_or_default())
    );
    for (i, (cpu, (rss, peak))) in cpu.iter().zip(&memory).enumerate() {
        println!("daemon {i}: CPU {cpu:.0} ms/s, RSS {rss:.1} MiB (peak {peak:.1} MiB)");
    }
    println!(
        "mosquitto: CPU {broker_cpu:.0} ms/s, RSS {:.1} MiB (peak {:.1} MiB)",
        broker_memory.0, broker_memory.1
    );
}
