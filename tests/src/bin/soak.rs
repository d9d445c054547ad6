//! Soak: continuous missions over a lossy pseudo-terminal link with random outages, against
//! the real `waylinkd` and `robot-emulator` binaries. Not part of the test run:
//!
//! ```sh
//! cargo run --release -p waylink-e2e --bin soak -- [MINUTES] [SEED]   # default 30 minutes, seed 1
//! ```
//!
//! Reports missions uploaded, completed and failed (and why), frames lost, and the daemon's
//! peak memory.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use serde_json::{Value, json};
use waylink_e2e::*;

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
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    // Outages of 1–8 s, one every 40–120 s, scripted into the emulator's link.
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
    let daemon = Daemon::start(
        &dir.0,
        &[format!("r1=serial:{}", robot.pty.as_deref().unwrap())],
    );
    let pid = daemon.process.0.id();
    println!(
        "soak: {minutes} min, seed {seed}, {} outages scripted, data in {}",
        outages.len(),
        dir.0.display()
    );
    let started = Instant::now();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut peak_rss = 0.0f64;
    let mut missions = 0u64;
    while started.elapsed() < duration {
        peak_rss = peak_rss.max(memory_mib(pid).1);
        let status = daemon.robot("r1");
        if status["link"] != "connected" {
            *counts
                .entry(format!(
                    "waited for link ({})",
                    status["link"].as_str().unwrap_or("?")
                ))
                .or_default() += 1;
            std::thread::sleep(Duration::from_millis(500));
            continue;
        }
        let n = rng.random_range(5..200usize);
        let waypoints: Vec<Value> = (0..n)
            .map(|i| json!({"x": 200.0 + 400.0 * (i as f64 * 0.7).sin().abs() + i as f64 * 0.01, "y": 200.0 + 300.0 * (i as f64 * 0.3).cos().abs()}))
            .collect();
        missions += 1;
        let (code, answer) =
            daemon.put_json("/api/robots/r1/mission", &json!({ "waypoints": waypoints }));
        if code != 202 {
            *counts
                .entry(format!(
                    "upload refused {code}: {}",
                    answer["error"].as_str().unwrap_or("")
                ))
                .or_default() += 1;
            daemon.post("/api/robots/r1/stop");
            continue;
        }
        let id = answer["mission_id"].as_str().unwrap_or("").to_string();
        let deadline = Instant::now() + Duration::from_secs(60);
        let upload = loop {
            let s = daemon.robot("r1");
            let state = s["mission"]["upload"]["state"]
                .as_str()
                .unwrap_or("")
                .to_string();
            if s["mission"]["upload"]["mission_id"] == id.as_str() && state != "uploading" {
                break (
                    state,
                    s["mission"]["upload"]["error"]
                        .as_str()
                        .unwrap_or("")
                        .to_string(),
                );
            }
            if Instant::now() > deadline {
                break ("stuck".into(), String::new());
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        if upload.0 != "completed" {
            *counts
                .entry(format!("upload {}: {}", upload.0, upload.1))
                .or_default() += 1;
            continue;
        }
        *counts.entry("upload completed".into()).or_default() += 1;
        let (code, answer) = daemon.post("/api/robots/r1/start");
        if code != 200 {
            *counts
                .entry(format!(
                    "start refused {code}: {}",
                    answer["error"].as_str().unwrap_or("")
                ))
                .or_default() += 1;
            continue;
        }
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let s = daemon.robot("r1");
            let state = s["mission"]["state"].as_str().unwrap_or("").to_string();
            if ["completed", "aborted", "interrupted"].contains(&state.as_str())
                && s["mission"]["mission_id"] == id.as_str()
            {
                // The stored run report says how the run ended.
                let (_, runs) = daemon.get("/api/robots/r1/runs").unwrap_or_default();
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
                *counts
                    .entry(format!("run {outcome} {reason}").trim().to_string())
                    .or_default() += 1;
                break;
            }
            if Instant::now() > deadline {
                *counts
                    .entry("run did not finish in 120 s".into())
                    .or_default() += 1;
                daemon.post("/api/robots/r1/stop");
                break;
            }
            peak_rss = peak_rss.max(memory_mib(pid).1);
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    let status = daemon.robot("r1");
    let stats = &status["stats"];
    let (_, runs) = daemon.get("/api/runs").unwrap_or_default();
    println!(
        "soak finished after {:.1} min: {missions} missions attempted, {} run reports stored",
        started.elapsed().as_secs_f64() / 60.0,
        runs.as_array().map_or(0, Vec::len)
    );
    for (what, n) in &counts {
        println!("  {n:5}  {what}");
    }
    println!(
        "  link: {} frames in, {} lost ({}%), {} CRC errors, {} retransmissions, {} link losses; daemon peak RSS {peak_rss:.1} MiB",
        stats["frames_in"],
        stats["lost_frames"],
        stats["loss_percent"],
        stats["crc_errors"],
        stats["retransmissions"],
        stats["link_losses"]
    );
}
