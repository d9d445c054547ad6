//! `robot-emulator calibrate`: UMBmark on the simulator, as anyone runs it.

use std::process::Command;

fn calibrate(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_robot-emulator"))
        .arg("calibrate")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn calibrate_prints_the_estimate_next_to_the_truth_as_one_json_object() {
    let output = calibrate(&[
        "--diameter-ratio",
        "1.005",
        "--track-width-error",
        "0.02",
        "--json",
    ]);
    assert!(output.status.success(), "{output:?}");
    let value: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let key = |name: &str| {
        value[name]
            .as_f64()
            .unwrap_or_else(|| panic!("{name}: {value}"))
    };
    assert!((key("e_d") - key("true_e_d")).abs() < 0.001, "{value}");
    assert!((key("e_b") - key("true_e_b")).abs() < 0.005, "{value}");
    assert!((key("true_e_b") - 1.02).abs() < 1e-12, "{value}");
    assert!(
        key("e_max_syst_after_mm") * 10.0 <= key("e_max_syst_before_mm"),
        "{value}"
    );
}

#[test]
fn calibrate_refuses_settings_out_of_range_and_says_which() {
    let output = calibrate(&["--diameter-ratio", "1.5"]);
    assert!(!output.status.success());
    let error = String::from_utf8_lossy(&output.stderr);
    assert!(error.contains("1 ± 0.1"), "{error}");
    let output = calibrate(&["--runs", "1"]);
    assert!(!output.status.success());
    let error = String::from_utf8_lossy(&output.stderr);
    assert!(error.contains("2 to 50"), "{error}");
}
