//! Soak: the real `waylinkd` for a long time under the faults of the example config, to tell
//! a leak from warm-up. Not part of the test run:
//!
//! ```sh
//! cargo run --release -p waylink-e2e --bin soak -- [MINUTES] [SEED]   # default 30 minutes, seed 1
//! ```
//!
//! Three robots, each driven without pause:
//! - `pty`: a `robot-emulator` behind a pseudo-terminal, 5 % loss, corruption and scripted
//!   outages of 1–8 s, missions of 5–200 waypoints uploaded and started over HTTP;
//! - `lossy`: the example config's in-process robot (10 % loss, 0.1 % corruption, 20 ± 10 ms
//!   latency and jitter), driven the same way;
//! - `fleet`: an in-process robot on a local mosquitto, driven by VDA 5050 orders of an MQTT
//!   master (needs `mosquitto`; scripts/install-test-deps.sh installs it).
//!
//! Two WebSocket clients watch the telemetry of `pty` and `lossy`: one reads every message, the
//! other one a message every 200 ms (newest-wins drops for it). Every 10 s the daemon's memory
//! is printed; at the end, for each robot, the starts the daemon accepted beside the runs it
//! stored (one run per start), how the runs ended, and the link's figures.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng, rngs::StdRng};
use rumqttc::QoS;
use serde_json::{Value, json};
use waylink_e2e::broker::{Broker, Heard, listen};
use waylink_e2e::*;

/// How often the daemon's memory is sampled.
const SAMPLE_EVERY: Duration = Duration::from_secs(10);

/// What happened to one robot's missions, by outcome.
#[derive(Default)]
struct Tally {
    /// Starts the daemon accepted (HTTP 200) or orders the gateway drove.
    starts: u64,
    /// Occurrences by what happened.
    counts: BTreeMap<String, u64>,
}

impl Tally {
    fn count(&mut self, what: impl Into<String>) {
        *self.counts.entry(what.into()).or_default() += 1;
    }
}

/// How the newest stored run of `robot` ended, from its run summary.
fn last_outcome(daemon: &Daemon, robot: &str) -> String {
    let (_, runs) = daemon
        .get(&format!("/api/robots/{robot}/runs"))
        .unwrap_or_default();
    let last = runs
        .as_array()
        .and_then(|r| r.last())
        .cloned()
        .unwrap_or_default();
    let outcome = last["outcome"].as_str().unwrap_or("unreported");
    let reason = last["reason"]
        .as_str()
        .map(|r| r.split(':').next().unwrap_or(r))
        .unwrap_or("");
    format!("run {outcome} {reason}").trim().to_string()
}

/// Uploads and starts missions on `robot` over HTTP until `until`, each to its end.
fn drive_over_http(daemon: &Daemon, robot: &str, seed: u64, until: Instant, tally: &Mutex<Tally>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let api = format!("/api/robots/{robot}");
    while Instant::now() < until {
        let status = daemon.robot(robot);
        if status["link"] != "connected" {
            let link = status["link"].as_str().unwrap_or("?");
            tally
                .lock()
                .unwrap()
                .count(format!("waited for link ({link})"));
            std::thread::sleep(Duration::from_millis(500));
            continue;
        }
        let n = rng.random_range(5..200usize);
        let waypoints: Vec<Value> = (0..n)
            .map(|i| json!({"x": 200.0 + 400.0 * (i as f64 * 0.7).sin().abs() + i as f64 * 0.01, "y": 200.0 + 300.0 * (i as f64 * 0.3).cos().abs()}))
            .collect();
        let (code, answer) = daemon.put_json(
            &format!("{api}/mission?from=robot"),
            &json!({ "waypoints": waypoints }),
        );
        if code != 202 {
            let error = answer["error"].as_str().unwrap_or("");
            tally
                .lock()
                .unwrap()
                .count(format!("upload refused {code}: {error}"));
            daemon.post(&format!("{api}/stop"));
            continue;
        }
        let id = answer["mission_id"].as_str().unwrap_or("").to_string();
        let deadline = Instant::now() + Duration::from_secs(60);
        let upload = loop {
            let s = daemon.robot(robot);
            let upload = &s["mission"]["upload"];
            let state = upload["state"].as_str().unwrap_or("").to_string();
            if upload["mission_id"] == id.as_str() && state != "uploading" {
                break format!("upload {state} {}", upload["error"].as_str().unwrap_or(""));
            }
            if Instant::now() > deadline {
                break "upload stuck".into();
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        tally.lock().unwrap().count(upload.trim());
        if upload.trim() != "upload completed" {
            continue;
        }
        let (code, answer) = daemon.post(&format!("{api}/start"));
        if code != 200 {
            let error = answer["error"].as_str().unwrap_or("");
            tally
                .lock()
                .unwrap()
                .count(format!("start refused {code}: {error}"));
            continue;
        }
        tally.lock().unwrap().starts += 1;
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let s = daemon.robot(robot);
            let state = s["mission"]["state"].as_str().unwrap_or("");
            if ["completed", "aborted", "interrupted"].contains(&state)
                && s["mission"]["mission_id"] == id.as_str()
            {
                tally.lock().unwrap().count(last_outcome(daemon, robot));
                break;
            }
            if Instant::now() > deadline {
                tally.lock().unwrap().count("run did not finish in 120 s");
                daemon.post(&format!("{api}/stop"));
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// A VDA 5050 master on the broker at `port`: sends `serial` two-node orders from where it
/// stands to alternating points, each after the last one ended, until `until`.
fn drive_over_mqtt(port: u16, serial: &str, until: Instant, tally: &Mutex<Tally>) {
    let latest: Arc<Mutex<Option<Value>>> = Arc::default();
    let record = latest.clone();
    let topic = format!("uagv/v2/waylink/{serial}");
    let client = listen(
        "soak-master",
        port,
        1 << 20,
        64,
        &format!("{topic}/state"),
        QoS::AtLeastOnce,
        move |heard| {
            if let Heard::Message(publish) = heard
                && let Ok(state) = serde_json::from_slice::<Value>(&publish.payload)
            {
                *record.lock().unwrap() = Some(state);
            }
        },
    );
    let state = |condition: &dyn Fn(&Value) -> bool, within: Duration| {
        let deadline = Instant::now() + within;
        loop {
            if let Some(state) = latest.lock().unwrap().clone().filter(|s| condition(s)) {
                return Some(state);
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    let targets = [(0.7, 0.3), (0.3, 0.6)];
    let mut header_id = 0u64;
    while Instant::now() < until {
        let Some(idle) = state(
            &|s| s["agvPosition"]["positionInitialized"] == true && s["driving"] == false,
            Duration::from_secs(30),
        ) else {
            tally
                .lock()
                .unwrap()
                .count("waited 30 s for an idle, positioned vehicle");
            continue;
        };
        header_id += 1;
        let (x, y) = (
            idle["agvPosition"]["x"].clone(),
            idle["agvPosition"]["y"].clone(),
        );
        let (tx, ty) = targets[header_id as usize % 2];
        let order_id = format!("soak-{header_id}");
        let node = |id: &str, sequence: u32, x: Value, y: Value| {
            json!({"nodeId": id, "sequenceId": sequence, "released": true, "actions": [],
                   "nodePosition": {"x": x, "y": y, "mapId": "arena", "allowedDeviationXY": 0.05}})
        };
        let order = json!({
            "headerId": header_id, "timestamp": "2026-12-20T10:00:00.00Z", "version": "2.1.0",
            "manufacturer": "waylink", "serialNumber": serial,
            "orderId": order_id, "orderUpdateId": 0,
            "nodes": [node("a", 0, x, y), node("b", 2, json!(tx), json!(ty))],
            "edges": [{"edgeId": "ab", "sequenceId": 1, "released": true,
                       "startNodeId": "a", "endNodeId": "b", "actions": []}]
        });
        if client
            .publish(
                format!("{topic}/order"),
                QoS::AtLeastOnce,
                false,
                order.to_string(),
            )
            .is_err()
        {
            tally.lock().unwrap().count("order not sent");
            continue;
        }
        let ended = state(
            &|s| {
                s["orderId"] == order_id.as_str()
                    && (s["errors"].as_array().is_some_and(|e| !e.is_empty())
                        || (s["nodeStates"].as_array().is_some_and(Vec::is_empty)
                            && s["driving"] == false))
            },
            Duration::from_secs(120),
        );
        let mut tally = tally.lock().unwrap();
        match ended {
            None => tally.count("order did not end in 120 s"),
            Some(s) => match s["errors"].as_array().and_then(|e| e.first()) {
                Some(error) => {
                    let kind = error["errorType"].as_str().unwrap_or("?");
                    tally.count(format!("order failed: {kind}"));
                }
                None => {
                    tally.starts += 1;
                    tally.count("order finished");
                }
            },
        }
    }
}

/// Reads `robot`'s telemetry until `until`, pausing `pause` after each message, reconnecting
/// when the socket closes; returns the messages read.
async fn watch(addr: String, robot: &str, pause: Duration, until: Instant) -> u64 {
    use futures_util::StreamExt;
    let until = tokio::time::Instant::from_std(until);
    let mut read = 0;
    while tokio::time::Instant::now() < until {
        let mut socket = telemetry(&addr, robot, "").await;
        // The deadline is checked before each read: a timeout whose message is ready returns
        // it however late, and the slow reader always has one waiting.
        while tokio::time::Instant::now() < until {
            let Ok(Some(Ok(_))) = tokio::time::timeout_at(until, socket.next()).await else {
                break;
            };
            read += 1;
            tokio::time::sleep(pause).await;
        }
    }
    read
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let minutes: f64 = args.get(1).and_then(|m| m.parse().ok()).unwrap_or(30.0);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let Some(duration) = Duration::try_from_secs_f64(minutes * 60.0)
        .ok()
        .filter(|d| !d.is_zero() && *d <= Duration::from_secs(7 * 24 * 3600))
    else {
        eprintln!("soak: MINUTES must be more than 0 and at most a week, got {minutes}");
        std::process::exit(2);
    };
    let Some(broker) = Broker::start("soak") else {
        eprintln!("soak: mosquitto is missing (scripts/install-test-deps.sh installs it)");
        std::process::exit(1);
    };
    let mut rng = StdRng::seed_from_u64(seed);
    // Outages of 1–8 s, one every 40–120 s, scripted into the pseudo-terminal robot's link.
    let mut outages = Vec::new();
    let mut t = rng.random_range(20_000..60_000u64);
    while t < duration.as_millis() as u64 {
        let length = rng.random_range(1_000..8_000u64);
        outages.push(format!("{t}-{}", t + length));
        t += length + rng.random_range(40_000..120_000u64);
    }
    let dir = TempDir::new("soak");
    let seed_text = seed.to_string();
    let mut emulator_args = vec![
        "--pty",
        "--speed",
        "10",
        "--loss",
        "0.05",
        "--corrupt",
        "0.0002",
        "--seed",
        &seed_text,
        "--telemetry-hz",
        "50",
    ];
    for outage in &outages {
        emulator_args.extend(["--outage", outage.as_str()]);
    }
    let robot = Emulator::start(&emulator_args, &dir.0.join("robot.log"));
    let broker_url = broker.url();
    let daemon = Daemon::start_with(
        &dir.0,
        &[
            format!("pty=serial:{}", robot.pty.as_deref().unwrap()),
            format!(
                "lossy=emulator:speed=10,loss=0.1,corrupt=0.001,latency=20,jitter=10,seed={seed}"
            ),
            "fleet=emulator:speed=10".to_string(),
        ],
        DaemonOptions {
            mqtt: Some(&broker_url),
            log_level: "warn",
            ..DaemonOptions::default()
        },
    );
    let pid = daemon.process.0.id();
    println!(
        "soak: {minutes} min, seed {seed}, {} outages scripted, data in {}",
        outages.len(),
        dir.0.display()
    );
    let started = Instant::now();
    let until = started + duration;
    let robots = ["pty", "lossy", "fleet"];
    let tallies: Vec<Mutex<Tally>> = robots.iter().map(|_| Mutex::default()).collect();
    let mut samples = Vec::new();
    let watched = std::thread::scope(|scope| {
        scope.spawn(|| drive_over_http(&daemon, "pty", seed, until, &tallies[0]));
        scope.spawn(|| drive_over_http(&daemon, "lossy", seed + 1, until, &tallies[1]));
        scope.spawn(|| drive_over_mqtt(broker.port(), "fleet", until, &tallies[2]));
        let watchers = scope.spawn(|| {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap();
            let addr = daemon.addr.clone();
            runtime.block_on(async {
                tokio::join!(
                    watch(addr.clone(), "pty", Duration::ZERO, until),
                    watch(addr, "lossy", Duration::from_millis(200), until),
                )
            })
        });
        while Instant::now() < until {
            let (rss, peak) = memory_mib(pid);
            let at = started.elapsed().as_secs();
            println!("  t {at:5} s  RSS {rss:6.1} MiB  peak {peak:6.1} MiB");
            samples.push((at, rss));
            std::thread::sleep(SAMPLE_EVERY.min(until.saturating_duration_since(Instant::now())));
        }
        watchers.join().unwrap()
    });
    println!(
        "soak finished after {:.1} min; WebSocket messages read: {} (every one), {} (one per 200 ms)",
        started.elapsed().as_secs_f64() / 60.0,
        watched.0,
        watched.1
    );
    for (name, tally) in robots.iter().zip(&tallies) {
        let tally = tally.lock().unwrap();
        let (_, runs) = daemon
            .get(&format!("/api/robots/{name}/runs"))
            .unwrap_or_default();
        let stored = runs.as_array().map_or(0, Vec::len);
        let verdict = if stored as u64 == tally.starts {
            "one run per start"
        } else {
            "MISMATCH"
        };
        println!(
            "{name}: {} starts, {stored} runs stored ({verdict})",
            tally.starts
        );
        for (what, n) in &tally.counts {
            println!("  {n:5}  {what}");
        }
        let stats = &daemon.robot(name)["stats"];
        println!(
            "  link: {} frames in, {} lost ({}%), {} CRC errors, {} retransmissions, {} link losses",
            stats["frames_in"],
            stats["lost_frames"],
            stats["loss_percent"],
            stats["crc_errors"],
            stats["retransmissions"],
            stats["link_losses"]
        );
    }
    println!("RSS by minute (MiB): minute, first sample, last sample");
    let mut minute = 0;
    while let Some(first) = samples.iter().find(|(at, _)| *at / 60 == minute) {
        let last = samples
            .iter()
            .rev()
            .find(|(at, _)| *at / 60 == minute)
            .unwrap_or(first);
        println!("  {minute:3}  {:6.1}  {:6.1}", first.1, last.1);
        minute += 1;
    }
    println!("daemon peak RSS {:.1} MiB", memory_mib(pid).1);
}
