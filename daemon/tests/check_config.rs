//! `waylinkd --check-config`: resolves the settings as a start would, prints what would run
//! (never the token) and exits 0, or prints why not and fails; it opens, binds and starts
//! nothing.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;

/// Runs `waylinkd --check-config ARGS…` without a token in the environment (or with `token`),
/// failing the test if it does not exit within 20 s (as a daemon that started would not).
fn check(args: &[&str], token: Option<&str>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_waylinkd"));
    command
        .arg("--check-config")
        .args(args)
        .env_remove("WAYLINK_TOKEN")
        .env("NO_COLOR", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(token) = token {
        command.env("WAYLINK_TOKEN", token);
    }
    let mut child = command.spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("waylinkd --check-config {args:?} did not exit within 20 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn write(dir: &Path, name: &str, content: &str) -> String {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, content).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn a_valid_file_prints_what_would_run_and_touches_nothing() {
    let dir = common::TempDir::new("check-config");
    // A start would fail on this port, busy here; the check binds nothing.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let data = dir.0.join("data");
    let config = write(
        &dir.0,
        "lab.toml",
        &format!(
            r#"
listen = "127.0.0.1:{port}"
data_dir = "{}"
token = "s3cret-lab-token"
link_timeout_ms = 1500

[robots]
epuck = "serial:/dev/ttyUSB7:57600"
bridge = "tcp:127.0.0.1:7000"
emu = "emulator:speed=5,loss=0.1"
"#,
            data.display()
        ),
    );
    let output = check(&["--config", &config], None);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{stdout}{}", text(&output.stderr));
    for line in [
        format!("config file: {config}"),
        format!("listen: 127.0.0.1:{port}"),
        format!("data dir: {}", data.display()),
        "token: set".to_string(),
        "link timeout: 1500 ms".to_string(),
        "foxglove: off".to_string(),
        "robot bridge: tcp:127.0.0.1:7000".to_string(),
        "robot emu: emulator:speed=5".to_string(),
        "robot epuck: serial:/dev/ttyUSB7:57600".to_string(),
        "settings are valid".to_string(),
    ] {
        assert!(
            stdout.lines().any(|l| l == line),
            "no `{line}` in:\n{stdout}"
        );
    }
    assert!(
        !stdout.contains("s3cret"),
        "the token is printed:\n{stdout}"
    );
    assert!(
        !data.exists(),
        "the check created the data directory {}",
        data.display()
    );
}

#[test]
fn flags_and_the_environment_count_as_at_a_start() {
    let output = check(&["--listen", "0.0.0.0:9000"], None);
    assert!(!output.status.success());
    let stderr = text(&output.stderr);
    assert!(stderr.contains("needs a bearer token"), "{stderr}");
    assert!(output.stdout.is_empty(), "{}", text(&output.stdout));

    let output = check(
        &[
            "--listen",
            "0.0.0.0:9000",
            "--robot",
            "r2=tcp:127.0.0.2:7000",
        ],
        Some("from-the-environment"),
    );
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(stdout.contains("listen: 0.0.0.0:9000"), "{stdout}");
    assert!(stdout.contains("token: set"), "{stdout}");
    assert!(stdout.contains("robot r2: tcp:127.0.0.2:7000"), "{stdout}");
    assert!(!stdout.contains("robot emu"), "{stdout}");
    assert!(!stdout.contains("from-the-environment"), "{stdout}");

    let output = check(&[], None);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(stdout.contains("config file: none"), "{stdout}");
    assert!(stdout.contains("token: not set"), "{stdout}");
    assert!(stdout.contains("robot emu: emulator:speed=1"), "{stdout}");
}

#[test]
fn a_bad_file_fails_with_the_reason_and_the_file() {
    let dir = common::TempDir::new("check-config-bad");
    let cases = [
        (
            "address.toml",
            "[robots]\nepuck = \"usb:/dev/ttyUSB0\"\n",
            "bad robot address `usb:/dev/ttyUSB0`",
        ),
        ("key.toml", "lisen = \"127.0.0.1:8080\"\n", "lisen"),
        (
            "public.toml",
            "listen = \"0.0.0.0:8080\"\n",
            "needs a bearer token",
        ),
        (
            "timeout.toml",
            "link_timeout_ms = 5\n",
            "link timeout 5 ms is outside",
        ),
    ];
    for (name, content, reason) in cases {
        let config = write(&dir.0, name, content);
        let output = check(&["--config", &config], None);
        let stderr = text(&output.stderr);
        assert!(
            !output.status.success(),
            "{name} passed:\n{}",
            text(&output.stdout)
        );
        assert!(
            stderr.contains(&config) && stderr.contains(reason),
            "{name}: no `{config}` and `{reason}` in:\n{stderr}"
        );
        assert!(output.stdout.is_empty(), "{}", text(&output.stdout));
    }
    let missing = dir.0.join("missing.toml");
    let output = check(&["--config", missing.to_str().unwrap()], None);
    let stderr = text(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains(&format!("cannot read {}", missing.display())),
        "{stderr}"
    );
}
