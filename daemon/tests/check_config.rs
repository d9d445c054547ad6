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
    let mut all = vec!["--check-config"];
    all.extend(args);
    waylinkd(&all, token)
}

/// Runs `waylinkd ARGS…` as [`check`] does.
fn waylinkd(args: &[&str], token: Option<&str>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_waylinkd"));
    command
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
            panic!("waylinkd {args:?} did not exit within 20 s");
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

/// One table of settings a start refuses: `--check-config` must refuse each of them too, with
/// the same reason, and a real start must exit with it before it serves.
#[test]
fn check_config_refuses_what_a_start_refuses() {
    let dir = common::TempDir::new("check-config-table");
    let missing = |name: &str| dir.0.join(name).to_str().unwrap().to_string();
    let (replay, ca) = (missing("missing.mcap"), missing("missing-ca.pem"));
    let replay_robot = format!("r1=replay:{replay}");
    let cases: [(&[&str], &str); 9] = [
        (&["--robot", "r1=emulator:param=k1=NaN"], "k1"),
        (&["--robot", "r1=emulator:param=d_t=0"], "d_t"),
        (&["--robot", "r1=emulator:param=v_max=1e9"], "v_max"),
        (
            &["--robot", "r1=emulator:param=k9=1"],
            "unknown parameter `k9`",
        ),
        (&["--robot", &replay_robot], "recording missing.mcap"),
        (
            &["--mqtt", "mqtts://127.0.0.1:8883", "--mqtt-ca", &ca],
            "cannot read the MQTT CA certificates",
        ),
        (
            &[
                "--robot",
                "r1=emulator:",
                "--robot",
                "r1=tcp:127.0.0.1:7000",
            ],
            "--robot `r1` is given twice",
        ),
        (&["--allowed-host", "x:99999"], "a port 1 to 65535"),
        (&["--robot", "r1=tcp:127.0.0.1:0"], "expected tcp:HOST:PORT"),
    ];
    let data = dir.0.join("data");
    for (args, reason) in cases {
        let output = check(args, None);
        let stderr = text(&output.stderr);
        assert!(
            !output.status.success(),
            "--check-config {args:?} passed:\n{}",
            text(&output.stdout)
        );
        assert!(
            stderr.contains(reason),
            "--check-config {args:?}: no `{reason}` in:\n{stderr}"
        );
        let mut start = vec![
            "--listen",
            "127.0.0.1:0",
            "--data-dir",
            data.to_str().unwrap(),
        ];
        start.extend(args);
        let output = waylinkd(&start, None);
        let stderr = text(&output.stderr);
        assert!(!output.status.success(), "a start with {args:?} ran");
        assert!(
            stderr.contains(reason),
            "a start with {args:?}: no `{reason}` in:\n{stderr}"
        );
    }
}
