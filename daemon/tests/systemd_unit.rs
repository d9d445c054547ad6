//! The systemd unit `deploy/waylinkd.service`: `systemd-analyze verify` accepts it (where the
//! tool exists), its command line resolves with the packaged settings file and keeps the data
//! in the unit's state directory, and the `.deb` metadata ships the binary and the settings
//! file where the unit expects them.

use std::path::Path;
use std::process::Command;

mod common;

const UNIT: &str = include_str!("../../deploy/waylinkd.service");

/// The values of `key=` in the unit, in order.
fn values(key: &str) -> Vec<&'static str> {
    UNIT.lines()
        .filter_map(|line| line.strip_prefix(key)?.strip_prefix('='))
        .collect()
}

/// `ExecStart=`, split into words.
fn exec_start() -> Vec<&'static str> {
    let lines = values("ExecStart");
    assert_eq!(lines.len(), 1, "one ExecStart= line");
    lines[0].split_whitespace().collect()
}

/// The word after `flag` in `ExecStart=`.
fn argument(flag: &str) -> &'static str {
    let words = exec_start();
    let at = words
        .iter()
        .position(|w| *w == flag)
        .unwrap_or_else(|| panic!("no {flag} in ExecStart="));
    words[at + 1]
}

#[test]
fn systemd_analyze_verify_accepts_the_unit() {
    let dir = common::TempDir::new("unit");
    std::fs::create_dir_all(&dir.0).unwrap();
    let binary = env!("CARGO_BIN_EXE_waylinkd");
    let installed = exec_start()[0];
    // verify checks that the binary exists: point ExecStart at the one just built.
    let unit = UNIT.replacen(
        &format!("ExecStart={installed} "),
        &format!("ExecStart=\"{binary}\" "),
        1,
    );
    assert_ne!(unit, UNIT);
    let path = dir.0.join("waylinkd.service");
    std::fs::write(&path, unit).unwrap();
    let output = match Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(&path)
        .output()
    {
        Ok(output) => output,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => {
            eprintln!(
                "\n!!!!!!!!!! systemd-analyze is missing (Debian's systemd package): deploy/waylinkd.service NOT VERIFIED !!!!!!!!!!\n"
            );
            return;
        }
        Err(error) => panic!("cannot run systemd-analyze: {error}"),
    };
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "systemd-analyze verify:\n{stderr}");
    let about_the_unit: Vec<_> = stderr
        .lines()
        .filter(|line| line.contains("waylinkd"))
        .collect();
    assert!(
        about_the_unit.is_empty(),
        "systemd-analyze verify warns:\n{}",
        about_the_unit.join("\n")
    );
}

#[test]
fn the_unit_runs_the_packaged_settings_with_its_state_directory() {
    assert_eq!(values("StateDirectory"), ["waylink"]);
    assert_eq!(argument("--data-dir"), "%S/waylink");
    assert_eq!(values("SupplementaryGroups"), ["dialout"]);
    assert_eq!(values("Restart"), ["on-failure"]);

    let manifest: toml::Table = toml::from_str(include_str!("../Cargo.toml")).unwrap();
    let deb = &manifest["package"]["metadata"]["deb"];
    let assets: Vec<(&str, &str)> = deb["assets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|asset| {
            (
                asset[0].as_str().unwrap(),
                asset[1].as_str().unwrap().trim_start_matches('/'),
            )
        })
        .collect();
    let installed = exec_start()[0].trim_start_matches('/');
    assert!(
        assets
            .iter()
            .any(|(source, target)| source.ends_with("/waylinkd")
                && (*target == installed || format!("{target}waylinkd") == installed)),
        "the .deb does not install the binary at /{installed}: {assets:?}"
    );
    let config = argument("--config");
    let (source, _) = assets
        .iter()
        .find(|(_, target)| *target == config.trim_start_matches('/'))
        .unwrap_or_else(|| panic!("the .deb does not install {config}: {assets:?}"));
    let conf_files: Vec<_> = deb["conf-files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert!(
        conf_files.contains(&config),
        "{config} is not a conf file: {conf_files:?}"
    );

    // The unit's command line, with the packaged settings file and a state directory here.
    let state = common::TempDir::new("state");
    let packaged = Path::new(env!("CARGO_MANIFEST_DIR")).join(source);
    let args: Vec<String> = exec_start()[1..]
        .iter()
        .map(|word| match *word {
            w if w == config => packaged.to_str().unwrap().to_string(),
            w => w.replace("%S", state.0.to_str().unwrap()),
        })
        .collect();
    let output = Command::new(env!("CARGO_BIN_EXE_waylinkd"))
        .args(&args)
        .arg("--check-config")
        .env_remove("WAYLINK_TOKEN")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let data_dir = format!("data dir: {}", state.0.join("waylink").display());
    assert!(
        stdout.lines().any(|l| l == data_dir),
        "no `{data_dir}` in:\n{stdout}"
    );
}
