//! The firmware on an emulated STM32F4: `scripts/qemu-robot.sh` (the qemu-stm32f405 image of
//! boards/ in `qemu-system-arm -machine netduinoplus2`), its link on a pseudo-terminal and
//! its monitor on a Unix socket.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::{Process, missing, pty_line, target_dir, wait_until, without_test_env};

/// The Rust target the board images are built for.
const BOARD_TARGET: &str = "thumbv7em-none-eabihf";

/// Whether QEMU and the board target are installed; says loudly which is missing if not
/// (a failure in CI).
pub fn available() -> bool {
    let qemu = Command::new("qemu-system-arm")
        .arg("--version")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|status| status.success());
    if !qemu {
        missing(
            "qemu-system-arm is missing (run scripts/install-test-deps.sh): QEMU robot tests NOT RUN",
        );
        return false;
    }
    let sysroot = Command::new("rustc")
        .args(["--print", "sysroot"])
        .output()
        .map(|output| String::from_utf8_lossy(&output.stdout).trim().to_string())
        .unwrap_or_default();
    let target = Path::new(&sysroot).join("lib/rustlib").join(BOARD_TARGET);
    if !target.exists() {
        missing(&format!(
            "the Rust target {BOARD_TARGET} is missing (run scripts/install-test-deps.sh): QEMU robot tests NOT RUN"
        ));
        return false;
    }
    true
}

/// A running QEMU robot, killed when dropped.
pub struct QemuRobot {
    /// The `scripts/qemu-robot.sh` process (QEMU itself, after the script's `exec`).
    pub process: Process,
    /// The robot's link: the pseudo-terminal of its USART3.
    pub pty: String,
    monitor: PathBuf,
}

impl QemuRobot {
    /// Boots the robot (building its image first if needed) with its monitor socket and log
    /// in `dir`.
    pub fn start(dir: &Path) -> Self {
        let monitor = dir.join("qemu-monitor.sock");
        let log = std::fs::File::create(dir.join("qemu.log")).unwrap();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/qemu-robot.sh");
        let mut command = Command::new(script);
        without_test_env(&mut command);
        let mut child = command
            .arg("--monitor")
            .arg(&monitor)
            .env("CARGO_TARGET_DIR", target_dir())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let process = Process(child);
        let pty = pty_line(stdout);
        Self {
            process,
            pty,
            monitor,
        }
    }

    /// Resets the machine through QEMU's monitor (`system_reset`): the firmware boots again.
    pub fn system_reset(&self) {
        let mut monitor = wait_until(Duration::from_secs(5), "QEMU's monitor socket", || {
            UnixStream::connect(&self.monitor).ok()
        });
        monitor.write_all(b"system_reset\n").unwrap();
        // The monitor answers with its banner and prompt, then the echoed command: read up to
        // the echo, so the command has been read before the connection closes.
        let mut reader = BufReader::new(monitor);
        let mut line = String::new();
        while reader.read_line(&mut line).unwrap() > 0 && !line.contains("system_reset") {
            line.clear();
        }
    }
}
