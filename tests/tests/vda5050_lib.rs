//! A master control Waylink did not write: `vda-5050-lib`'s `MasterController` (its 2.0.0
//! dialect, every message it receives and sends validated against its own schemas) drives a
//! daemon of two emulated robots started with `--vda5050-version 2.0.0`, from the Node script
//! `tests/vda5050/master.js`: it tracks both robots, assigns an order of three nodes, updates
//! it and sees it finish, pauses and resumes a robot, cancels an order and requests a
//! factsheet. Without Node or the library (both installed by `scripts/install-test-deps.sh`)
//! the test says so and passes, except in CI (`CI=true`), where that is a failure.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use waylink_e2e::broker::Broker;
use waylink_e2e::*;

/// The whole script's deadline (each of its steps has 20 s).
const SCRIPT: Duration = Duration::from_secs(180);

#[test]
fn vda_5050_lib_master_controller_drives_two_robots() {
    let modules = repo_target().join("test-deps/node_modules");
    let node = Command::new("node").arg("--version").output();
    if node.is_err() || !modules.join("vda-5050-lib/package.json").exists() {
        missing(
            "node or vda-5050-lib is missing (run scripts/install-test-deps.sh): vda-5050-lib test NOT RUN",
        );
        return;
    }
    let Some(broker) = Broker::start("vda5050-lib") else {
        return;
    };
    bin("waylinkd");
    let dir = TempDir::new("vda5050-lib");
    let robots = ["r1", "r2"].map(|r| format!("{r}=emulator:speed=5"));
    let options = DaemonOptions {
        mqtt: Some(&broker.url()),
        ready_within: Duration::from_secs(20),
        args: &["--vda5050-version", "2.0.0"],
        ..DaemonOptions::default()
    };
    let daemon = Daemon::start_with(&dir.0, &robots, options);
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("vda5050/master.js");
    let log = dir.0.join("master.log");
    let child = Command::new("node")
        .arg(&script)
        .args([broker.url().as_str(), "r1", "r2"])
        .env("NODE_PATH", &modules)
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut master = Process(child);
    let started = Instant::now();
    let status = wait_until(SCRIPT, "the master script to end", || {
        master.0.try_wait().unwrap()
    });
    let output = std::fs::read_to_string(&log).unwrap();
    eprintln!("{output}");
    assert!(
        status.success(),
        "the master failed ({status}):\n{output}\nthe daemon's log ends:\n{}",
        daemon.log_tail(40)
    );
    assert!(output.contains("all steps passed"), "{output}");
    eprintln!(
        "vda-5050-lib test: {:.1} s",
        started.elapsed().as_secs_f64()
    );
}
