//! The async shell around the firmware: a robot host task that keeps robot time running,
//! shapes both directions of the link with [`SimLink`] (baud pacing and seeded faults), and
//! serves whichever connection is attached: a pseudo-terminal, a serial device, a TCP
//! client, or an in-memory stream (the daemon's in-process emulator).
//!
//! Link timing (baud rate, latency, jitter, outages) and the firmware's protocol timers run
//! on the wall clock; with `speed` K the control loop simulates K ms of robot time per
//! millisecond.

use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior};
use waylink_firmware::control::Odometry;
use waylink_firmware::params::{ParamError, RobotParams};
use waylink_firmware::{Direction, Firmware, FirmwareConfig, LinkTx, Pose, Steppers, Wheel};
use waylink_host::stream::Stream;
use waylink_host::umbmark::Geometry;
use waylink_protocol::sim::{LinkModel, SimLink, SimLinkStats};
use waylink_protocol::{MAX_FRAME_LEN, Millis, MissionEvent, MissionState};

/// Waypoint storage of the emulated robot; the announced capacity may be lower.
pub const MAX_CAPACITY: usize = 8192;

/// The emulated robot's firmware: the portable firmware with room for [`MAX_CAPACITY`]
/// waypoints.
pub type EmulatedFirmware = Firmware<MAX_CAPACITY>;

/// Boots the firmware with `config` and `boot_id`, on the heap (its mission storage is
/// 128 KiB), or says which parameter of `config` is out of range.
pub fn boot(config: FirmwareConfig, boot_id: u32) -> Result<Box<EmulatedFirmware>, ParamError> {
    Firmware::new(config, &mut || boot_id).map(Box::new)
}

/// Runs `robot_ms` more milliseconds of robot time at link time `now`: the stepper ticks
/// they hold (the remainder carried in `carry`, in ticks), then the link-clock timers.
pub fn advance(firmware: &mut EmulatedFirmware, now: Millis, robot_ms: f64, carry: &mut f64) {
    advance_wheels(firmware, &mut (), now, robot_ms, carry);
}

/// [`advance`], with every tick's steps going to `wheels` (the true pose's [`TrueWheels`]).
pub fn advance_wheels(
    firmware: &mut EmulatedFirmware,
    wheels: &mut impl Wheels,
    now: Millis,
    robot_ms: f64,
    carry: &mut f64,
) {
    *carry += robot_ms / (firmware.params().tick * 1000.0);
    let ticks = carry.floor();
    *carry -= ticks;
    for _ in 0..ticks as u64 {
        firmware.tick(wheels);
        wheels.end_tick();
    }
    firmware.poll(now);
}

/// Steppers that see whole ticks: the steps of one [`Firmware::tick`], then its end.
pub trait Wheels: Steppers {
    /// The tick's steps are all taken.
    fn end_tick(&mut self);
}

impl Wheels for () {
    fn end_tick(&mut self) {}
}

/// The wheels of an emulated robot as they really roll: a second dead reckoning, with the
/// true geometry, of the steps the firmware takes. Its pose is the tape measure's.
#[derive(Debug, Clone, Copy)]
pub struct TrueWheels {
    odometry: Odometry,
    tick: [i32; 2],
}

impl TrueWheels {
    /// Wheels of geometry `truth` (the rest of `params` as the robot's) standing at `pose`.
    pub fn new(params: &RobotParams, truth: Geometry, pose: Pose) -> Self {
        Self {
            odometry: Odometry::new(&truth.applied_to(*params), pose),
            tick: [0; 2],
        }
    }

    /// Where the robot really is.
    pub fn pose(&self) -> Pose {
        self.odometry.pose()
    }
}

impl Steppers for TrueWheels {
    fn step(&mut self, wheel: Wheel, direction: Direction) {
        let step = match direction {
            Direction::Forward => 1,
            Direction::Backward => -1,
        };
        self.tick[usize::from(wheel == Wheel::Left)] = step;
    }
}

impl Wheels for TrueWheels {
    fn end_tick(&mut self) {
        let [right, left] = std::mem::take(&mut self.tick);
        self.odometry.step(right, left);
    }
}

/// A transmit side that is always ready and keeps every frame the robot hands over: the
/// in-memory link of tests that carry frames between a robot and a session themselves.
#[derive(Debug, Default)]
pub struct Frames(pub Vec<Vec<u8>>);

impl LinkTx for Frames {
    fn ready(&mut self) -> bool {
        true
    }

    fn send(&mut self, frame: &[u8]) {
        self.0.push(frame.to_vec());
    }
}

/// The downlink as the firmware's transmit side: ready when the paced wire is free.
struct Downlink<'a> {
    link: &'a mut SimLink,
    now: Millis,
}

impl LinkTx for Downlink<'_> {
    fn ready(&mut self) -> bool {
        self.link.wire_free_at() <= self.now
    }

    fn send(&mut self, frame: &[u8]) {
        self.link.send(self.now, frame);
    }
}

/// How the link and the robot's host behave.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// Robot time per link time.
    pub speed: f64,
    /// Ground → robot direction.
    pub uplink: LinkModel,
    /// Robot → ground direction.
    pub downlink: LinkModel,
    /// Seed of the fault draws.
    pub seed: u64,
    /// The wheels' true geometry ([`TrueWheels`]); `None`: the one the robot boots with.
    pub wheels: Option<Geometry>,
}

impl Default for LinkConfig {
    /// Real time, a clean 115200-baud line both ways, true wheels as the robot believes.
    fn default() -> Self {
        Self {
            speed: 1.0,
            uplink: LinkModel::default(),
            downlink: LinkModel::default(),
            seed: 0,
            wheels: None,
        }
    }
}

/// What the link did, for logs and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkReport {
    /// Ground → robot.
    pub uplink: SimLinkStats,
    /// Robot → ground.
    pub downlink: SimLinkStats,
    /// Frames dropped because the connection's writer was not keeping up.
    pub write_overflows: u64,
    /// Connections served.
    pub connections: u64,
}

/// Frames in flight towards the robot beyond which new ones are dropped (a UART overrun).
const UPLINK_BACKLOG: usize = 256;
/// Frames queued for the connection's writer beyond which new ones are dropped.
const WRITE_BACKLOG: usize = 64;

struct Connection {
    reader: Box<dyn AsyncRead + Unpin + Send>,
    writer: mpsc::Sender<Vec<u8>>,
}

fn attach(stream: impl Stream) -> Connection {
    let (reader, mut writer) = tokio::io::split(stream);
    let (tx, mut rx) = mpsc::channel::<Vec<u8>>(WRITE_BACKLOG);
    tokio::spawn(async move {
        while let Some(frame) = rx.recv().await {
            if writer.write_all(&frame).await.is_err() || writer.flush().await.is_err() {
                break;
            }
        }
    });
    Connection {
        reader: Box::new(reader),
        writer: tx,
    }
}

/// Splits a byte stream into frames at each 0x00 delimiter, bounding what it holds.
#[derive(Default)]
struct FrameSplitter {
    partial: Vec<u8>,
}

impl FrameSplitter {
    fn push(&mut self, bytes: &[u8], mut on_frame: impl FnMut(&[u8])) {
        for &byte in bytes {
            self.partial.push(byte);
            if byte == 0 || self.partial.len() >= 2 * MAX_FRAME_LEN {
                on_frame(&self.partial);
                self.partial.clear();
            }
        }
    }
}

/// Attaches connections to a running robot: every stream sent replaces the previous one.
#[derive(Clone)]
pub struct RobotHandle {
    connections: mpsc::Sender<Box<dyn Stream>>,
    report: watch::Receiver<LinkReport>,
    true_pose: watch::Receiver<Pose>,
}

impl RobotHandle {
    /// Serves `stream` from now on, dropping any previous connection.
    pub async fn connect(&self, stream: impl Stream) -> bool {
        self.connections.send(Box::new(stream)).await.is_ok()
    }

    /// What the link has done so far.
    pub fn report(&self) -> LinkReport {
        *self.report.borrow()
    }

    /// Where the robot really is ([`TrueWheels`]): what a tape measure gives, not what the
    /// robot believes.
    pub fn true_pose(&self) -> Pose {
        *self.true_pose.borrow()
    }
}

/// Spawns the robot host task: `firmware` runs until `shutdown` turns true (or every handle
/// is dropped and the connection ends). Returns a handle to attach connections with.
pub fn spawn_robot(
    firmware: Box<EmulatedFirmware>,
    link: LinkConfig,
    shutdown: watch::Receiver<bool>,
) -> (RobotHandle, tokio::task::JoinHandle<Box<EmulatedFirmware>>) {
    let (connections_tx, connections_rx) = mpsc::channel(4);
    let (report_tx, report_rx) = watch::channel(LinkReport::default());
    let (pose_tx, pose_rx) = watch::channel(firmware.pose());
    let task = tokio::spawn(run_robot(
        firmware,
        link,
        connections_rx,
        Reports {
            link: report_tx,
            true_pose: pose_tx,
        },
        shutdown,
    ));
    (
        RobotHandle {
            connections: connections_tx,
            report: report_rx,
            true_pose: pose_rx,
        },
        task,
    )
}

async fn read_some(connection: &mut Option<Connection>, buf: &mut [u8]) -> std::io::Result<usize> {
    match connection {
        Some(c) => c.reader.read(buf).await,
        None => std::future::pending().await,
    }
}

/// What the robot host task publishes.
struct Reports {
    link: watch::Sender<LinkReport>,
    true_pose: watch::Sender<Pose>,
}

async fn run_robot(
    mut firmware: Box<EmulatedFirmware>,
    link: LinkConfig,
    mut connections: mpsc::Receiver<Box<dyn Stream>>,
    reports: Reports,
    mut shutdown: watch::Receiver<bool>,
) -> Box<EmulatedFirmware> {
    let truth = link.wheels.unwrap_or(Geometry::of(firmware.params()));
    let mut wheels = TrueWheels::new(firmware.params(), truth, firmware.pose());
    let start = Instant::now();
    let now_ms = || start.elapsed().as_millis() as Millis;
    let mut uplink = SimLink::new(link.uplink.clone(), link.seed.wrapping_mul(2));
    let mut downlink = SimLink::new(
        link.downlink.clone(),
        link.seed.wrapping_mul(2).wrapping_add(1),
    );
    let mut splitter = FrameSplitter::default();
    let mut connection: Option<Connection> = None;
    let mut report = LinkReport::default();
    let mut ticker = tokio::time::interval(Duration::from_millis(1));
    ticker.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut buf = vec![0u8; 4096];
    let mut last_ms: Millis = 0;
    let mut tick_carry = 0.0f64;
    let mut seen = Seen::of(&firmware);
    let mut handles_gone = false;
    loop {
        tokio::select! {
            _ = ticker.tick() => {
                let now = now_ms();
                let believed = firmware.pose();
                while let Some(frame) = uplink.receive(now) {
                    firmware.receive(now, &frame);
                }
                // A pose set from the ground (no wheel moves while frames are taken) is where
                // the operator put the robot: its wheels stand there too.
                if firmware.pose() != believed {
                    wheels = TrueWheels::new(firmware.params(), truth, firmware.pose());
                }
                advance_wheels(&mut firmware, &mut wheels, now, (now - last_ms) as f64 * link.speed, &mut tick_carry);
                reports.true_pose.send_replace(wheels.pose());
                last_ms = now;
                log_change(&firmware, &mut seen);
                firmware.transmit(&mut Downlink { link: &mut downlink, now });
                while let Some(frame) = downlink.receive(now) {
                    if let Some(c) = &connection
                        && c.writer.try_send(frame).is_err()
                    {
                        report.write_overflows += 1;
                    }
                }
                report.uplink = uplink.stats();
                report.downlink = downlink.stats();
                reports.link.send_replace(report);
            }
            read = read_some(&mut connection, &mut buf) => match read {
                Ok(0) | Err(_) => {
                    tracing::info!("ground station disconnected");
                    connection = None;
                }
                Ok(n) => {
                    let now = now_ms();
                    splitter.push(&buf[..n], |frame| {
                        if uplink.in_flight() < UPLINK_BACKLOG {
                            uplink.send(now, frame);
                        }
                    });
                }
            },
            stream = connections.recv(), if !handles_gone => match stream {
                Some(stream) => {
                    tracing::info!("ground station connected");
                    report.connections += 1;
                    splitter = FrameSplitter::default();
                    firmware.on_connect();
                    connection = Some(attach(stream));
                }
                None => handles_gone = true,
            },
            _ = shutdown.changed() => break,
        }
    }
    firmware
}

/// What the host has logged of the firmware: its mission state and whether its failsafe had
/// fired.
#[derive(Clone, Copy, PartialEq)]
struct Seen {
    state: MissionState,
    failsafe: bool,
}

impl Seen {
    fn of(firmware: &EmulatedFirmware) -> Self {
        Self {
            state: firmware.state(),
            failsafe: firmware.failsafe().is_some(),
        }
    }
}

/// Logs what changed since `seen`: a warning when the failsafe fires (whether it stops the
/// robot or lets it carry on) and when the robot stalls, which happen unasked.
fn log_change(firmware: &EmulatedFirmware, seen: &mut Seen) {
    let now = Seen::of(firmware);
    if now == *seen {
        return;
    }
    if now.failsafe
        && !seen.failsafe
        && let Some(MissionEvent::Failsafe {
            silent_ms, stopped, ..
        }) = firmware.failsafe()
    {
        tracing::warn!(silent_ms, stopped, "failsafe: ground station silent");
    }
    if now.state != seen.state {
        match (now.state, firmware.last_stall()) {
            (MissionState::Stalled, Some(stall)) => tracing::warn!(
                target = stall.target,
                distance_mm = stall.distance,
                stalled_ms = stall.stalled_ms,
                "stalled: no progress toward the target"
            ),
            (state, _) => tracing::debug!(%state, "mission state"),
        }
    }
    *seen = now;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn true_wheels_integrate_each_ticks_steps_with_the_true_geometry() {
        let params = RobotParams::default();
        let start = Pose::default();
        let nominal = Geometry::of(&params);
        let mut same = TrueWheels::new(&params, nominal, start);
        let mut reference = Odometry::new(&params, start);
        let mut larger_right = TrueWheels::new(&params, nominal.with_errors(1.01, 0.0), start);
        let ticks = [
            [Some(Direction::Forward), Some(Direction::Forward)],
            [Some(Direction::Forward), None],
            [None, Some(Direction::Backward)],
            [Some(Direction::Backward), Some(Direction::Forward)],
        ];
        for _ in 0..200 {
            for tick in ticks {
                for wheels in [&mut same, &mut larger_right] {
                    for (wheel, direction) in [Wheel::Right, Wheel::Left].into_iter().zip(tick) {
                        if let Some(direction) = direction {
                            wheels.step(wheel, direction);
                        }
                    }
                    wheels.end_tick();
                }
                let step = |d: Option<Direction>| match d {
                    Some(Direction::Forward) => 1,
                    Some(Direction::Backward) => -1,
                    None => 0,
                };
                reference.step(step(tick[0]), step(tick[1]));
            }
        }
        assert_eq!(same.pose(), reference.pose());
        // The larger right wheel turns the robot further left than it believes.
        // (Net 200 steps a wheel: 200 · 0.13 mm · 1 % / 54 mm ≈ 0.0048 rad.)
        let turned = larger_right.pose().theta - reference.pose().theta;
        assert!((0.004..0.006).contains(&turned), "{turned}");
    }
}
