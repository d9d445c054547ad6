//! The robot side of the protocol, sans-IO: what the e-puck's firmware does with the bytes
//! of its serial line.
//!
//! The shell feeds received bytes with [`Firmware::receive`], moves time on with
//! [`Firmware::advance`] and sends what [`Firmware::poll_transmit`] returns. Two clocks come
//! in: the link clock (ms, wall time: telemetry rate, failsafe timeout, staging timeout),
//! and the robot time to simulate (ms of control loop), which runs faster than the link
//! clock under `--speed`.

use std::collections::VecDeque;

use waylink_protocol::liveness::DEFAULT_LINK_TIMEOUT_MS;
use waylink_protocol::mission::DEFAULT_STAGING_TIMEOUT_MS;
use waylink_protocol::{
    AckResult, Command, CommandDeduper, CommandRefusal, FrameDecoder, FrameEncoder, GroundMessage,
    Liveness, MAX_FRAME_LEN, Millis, MissionEvent, MissionReceiver, MissionState, PROTOCOL_VERSION,
    RobotMessage, Telemetry,
};

use crate::control::{Drive, PeriodReport, Point, Pose, Stall, StallDetector, pose_error};
use crate::params::RobotParams;

/// Waypoint storage of the emulated robot; the announced capacity may be lower.
pub const MAX_CAPACITY: usize = 8192;

/// Telemetry frames allowed to wait for the wire; older ones are dropped for newer.
const TELEMETRY_BACKLOG: usize = 4;
/// Frames of any kind allowed to wait for the wire; beyond, the least needed is dropped (see
/// [`Firmware::poll_transmit`]).
pub const OUTBOX_LIMIT: usize = 64;

/// How much a queued message is needed, least first: what goes first when the outbox is full.
/// The newest telemetry frame counts as much as an ack.
fn keep_rank(message: &RobotMessage, newest_telemetry: bool) -> u8 {
    match message {
        RobotMessage::Telemetry(_) if !newest_telemetry => 0,
        RobotMessage::Hello { .. } | RobotMessage::Heartbeat { .. } => 1,
        RobotMessage::Event(_) => 3,
        _ => 2,
    }
}

/// Default stall timeout, ms of robot time.
pub const DEFAULT_STALL_TIMEOUT_MS: u32 = 5000;

/// What the robot does when the ground station goes silent while it drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeAction {
    /// Stop at once; the mission ends in state `Failsafe`.
    Stop,
    /// Keep driving the mission.
    Continue,
}

/// Settings of the emulated robot.
#[derive(Debug, Clone)]
pub struct FirmwareConfig {
    /// Robot and controller parameters.
    pub params: RobotParams,
    /// Dead-reckoned pose at boot.
    pub start_pose: Pose,
    /// Waypoints a mission may hold (at most [`MAX_CAPACITY`]).
    pub capacity: u16,
    /// Telemetry frames per second of link time, 1 to 200.
    pub telemetry_hz: u16,
    /// Ground silence after which the failsafe acts, ms of link time.
    pub failsafe_timeout_ms: u32,
    /// What the failsafe does.
    pub failsafe_action: FailsafeAction,
    /// Robot time without progress toward the target after which the robot stops and ends
    /// the mission `Stalled`, ms (0: never).
    pub stall_timeout_ms: u32,
    /// Protocol version written in frames (a different one emulates incompatible firmware).
    pub protocol_version: u8,
    /// Id of this boot; the shell draws a fresh random one at every start.
    pub boot_id: u32,
}

impl Default for FirmwareConfig {
    /// The paper's robot at (200, 200, 0), 1024 waypoints, 50 Hz telemetry, a 3 s stop
    /// failsafe, a 5 s stall timeout, this protocol version, boot id 1.
    fn default() -> Self {
        Self {
            params: RobotParams::default(),
            start_pose: Pose {
                x: 200.0,
                y: 200.0,
                theta: 0.0,
            },
            capacity: 1024,
            telemetry_hz: 50,
            failsafe_timeout_ms: DEFAULT_LINK_TIMEOUT_MS,
            failsafe_action: FailsafeAction::Stop,
            stall_timeout_ms: DEFAULT_STALL_TIMEOUT_MS,
            protocol_version: PROTOCOL_VERSION,
            boot_id: 1,
        }
    }
}

/// A failsafe that fired and is reported again when the ground is heard from.
#[derive(Debug, Clone, Copy)]
struct FailsafeReport {
    event: MissionEvent,
    pending: bool,
}

/// The emulated robot's firmware.
pub struct Firmware {
    config: FirmwareConfig,
    drive: Drive,
    receiver: Box<MissionReceiver<MAX_CAPACITY>>,
    mission: Vec<Point>,
    state: MissionState,
    deduper: CommandDeduper,
    encoder: FrameEncoder,
    decoder: FrameDecoder<GroundMessage>,
    ground: Liveness,
    outbox: VecDeque<RobotMessage>,
    robot_ms: u64,
    unsimulated_ms: u64,
    next_telemetry_ms: f64,
    last_period: Option<PeriodReport>,
    failsafe: Option<FailsafeReport>,
    stall: StallDetector,
    telemetry_dropped: u64,
    replies_dropped: u64,
}

impl Firmware {
    /// Boots the robot: no mission, the start pose, a `Hello` queued.
    pub fn new(config: FirmwareConfig) -> Self {
        let mut firmware = Self {
            drive: Drive::new(config.params, config.start_pose),
            receiver: Box::new(MissionReceiver::new(
                config.capacity,
                DEFAULT_STAGING_TIMEOUT_MS,
            )),
            mission: Vec::new(),
            state: MissionState::Empty,
            deduper: CommandDeduper::new(),
            encoder: FrameEncoder::with_version(config.protocol_version),
            decoder: FrameDecoder::with_version(config.protocol_version),
            ground: Liveness::new(config.failsafe_timeout_ms),
            outbox: VecDeque::new(),
            robot_ms: 0,
            unsimulated_ms: 0,
            next_telemetry_ms: 0.0,
            last_period: None,
            failsafe: None,
            stall: StallDetector::new(u64::from(config.stall_timeout_ms)),
            telemetry_dropped: 0,
            replies_dropped: 0,
            config,
        };
        firmware.queue(firmware.hello());
        firmware
    }

    /// Mission state.
    pub fn state(&self) -> MissionState {
        self.state
    }

    /// Dead-reckoned pose.
    pub fn pose(&self) -> Pose {
        self.drive.pose()
    }

    /// The mission held, as received.
    pub fn mission(&self) -> &[waylink_protocol::Point] {
        self.receiver.mission()
    }

    /// Robot time since boot, ms.
    pub fn robot_ms(&self) -> u64 {
        self.robot_ms
    }

    /// The parameters in use.
    pub fn params(&self) -> &RobotParams {
        self.drive.params()
    }

    /// Telemetry frames dropped because the wire was busy.
    pub fn telemetry_dropped(&self) -> u64 {
        self.telemetry_dropped
    }

    /// Frames other than telemetry dropped because the outbox was full.
    pub fn replies_dropped(&self) -> u64 {
        self.replies_dropped
    }

    /// A new ground connection: forgets the previous one's half-received frame and the
    /// answers queued for it, keeping events and telemetry, and introduces itself with a
    /// `Hello` ahead of them (as at boot, so the ground learns the boot id first).
    pub fn on_connect(&mut self) {
        self.decoder.reset();
        self.outbox
            .retain(|m| matches!(m, RobotMessage::Event(_) | RobotMessage::Telemetry(_)));
        self.outbox.push_front(self.hello());
    }

    fn hello(&self) -> RobotMessage {
        RobotMessage::Hello {
            protocol_version: self.config.protocol_version,
            boot_id: self.config.boot_id,
            waypoint_capacity: self.receiver.capacity(),
            mission: self.receiver.summary(self.state),
        }
    }

    fn queue(&mut self, message: RobotMessage) {
        if matches!(message, RobotMessage::Telemetry(_)) {
            let waiting = self
                .outbox
                .iter()
                .filter(|m| matches!(m, RobotMessage::Telemetry(_)))
                .count();
            if waiting >= TELEMETRY_BACKLOG
                && let Some(oldest) = self
                    .outbox
                    .iter()
                    .position(|m| matches!(m, RobotMessage::Telemetry(_)))
            {
                self.outbox.remove(oldest);
                self.telemetry_dropped += 1;
            }
        }
        self.outbox.push_back(message);
        if self.outbox.len() > OUTBOX_LIMIT {
            let newest = self
                .outbox
                .iter()
                .rposition(|m| matches!(m, RobotMessage::Telemetry(_)));
            let least = (0..self.outbox.len())
                .min_by_key(|&i| keep_rank(&self.outbox[i], Some(i) == newest));
            if let Some(dropped) = least.and_then(|i| self.outbox.remove(i)) {
                match dropped {
                    RobotMessage::Telemetry(_) => self.telemetry_dropped += 1,
                    _ => self.replies_dropped += 1,
                }
            }
        }
    }

    fn event(&mut self, event: MissionEvent) {
        self.queue(RobotMessage::Event(event));
    }

    /// The next frame to put on the wire, encoded, if any.
    ///
    /// At most [`OUTBOX_LIMIT`] frames wait (at most 4 of them telemetry, the newest). When a
    /// flood of requests fills the outbox, the oldest of the least needed goes: older telemetry,
    /// then hello and heartbeat answers (the ground repeats those), then acks (the ground
    /// resends the command and gets the same answer) and the newest telemetry, events last.
    pub fn poll_transmit(&mut self) -> Option<Vec<u8>> {
        let message = self.outbox.pop_front()?;
        let mut buf = [0u8; MAX_FRAME_LEN];
        match self.encoder.encode(&message, &mut buf) {
            Ok(frame) => Some(frame.to_vec()),
            Err(error) => {
                tracing::error!(?message, %error, "cannot encode");
                None
            }
        }
    }

    /// Handles bytes received from the ground at link time `now`.
    pub fn receive(&mut self, now: Millis, mut bytes: &[u8]) {
        while let Some(result) = self.decoder.decode_next(&mut bytes) {
            match result {
                Ok(frame) => self.on_message(now, &frame.message),
                Err(error) => tracing::debug!(%error, "dropped a ground frame"),
            }
        }
    }

    fn on_message(&mut self, now: Millis, message: &GroundMessage) {
        self.ground.on_frame(now);
        if let Some(report) = self.failsafe.as_mut().filter(|r| r.pending) {
            report.pending = false;
            let event = report.event;
            self.event(event);
        }
        match *message {
            GroundMessage::Hello { .. } => {
                self.deduper.clear();
                self.queue(self.hello());
            }
            GroundMessage::Heartbeat { time_ms } => self.queue(RobotMessage::Heartbeat {
                echo_ms: time_ms,
                time_ms: self.robot_ms as u32,
                mission: self.receiver.summary(self.state),
            }),
            GroundMessage::Command { id, command } => {
                let result = match self.deduper.answered(id) {
                    Some(result) => result,
                    None => {
                        let result = self.execute(command);
                        self.deduper.record(id, result);
                        result
                    }
                };
                self.queue(RobotMessage::Ack { id, result });
            }
            _ => {
                let busy = matches!(self.state, MissionState::Running | MissionState::Paused);
                let received = self.receiver.on_message(now, message, busy);
                if let Some(reply) = received.reply {
                    self.queue(reply);
                }
                if received.switched {
                    self.switch_mission();
                }
            }
        }
    }

    fn switch_mission(&mut self) {
        self.mission = self
            .receiver
            .mission()
            .iter()
            .map(|p| Point {
                x: f64::from(p.x),
                y: f64::from(p.y),
            })
            .collect();
        self.state = MissionState::Ready;
        self.drive.restart();
        self.last_period = None;
        let summary = self.receiver.summary(self.state);
        self.event(MissionEvent::Accepted {
            mission_id: summary.mission_id,
            count: summary.count,
            crc: summary.crc,
        });
    }

    fn execute(&mut self, command: Command) -> AckResult {
        use MissionState::*;
        let refuse = |reason| AckResult::Refused(reason);
        let wrong = |state| AckResult::Refused(CommandRefusal::WrongState(state));
        let mission_id = self.receiver.mission_id();
        match (command, self.state) {
            (Command::Start, Empty) => refuse(CommandRefusal::NoMission),
            (Command::Start, state @ (Running | Paused)) => wrong(state),
            (Command::Start, _) => {
                self.drive.restart();
                self.state = Running;
                self.failsafe = None;
                self.stall.reset();
                self.event(MissionEvent::Started { mission_id });
                AckResult::Done
            }
            (Command::Stop, Running | Paused) => {
                self.drive.halt();
                self.state = Aborted;
                self.event(MissionEvent::Aborted { mission_id });
                AckResult::Done
            }
            (Command::Stop, _) => AckResult::Done,
            (Command::Pause, Running) => {
                self.drive.halt();
                self.state = Paused;
                AckResult::Done
            }
            (Command::Pause, state) => wrong(state),
            (Command::Resume, Paused) => {
                self.state = Running;
                self.stall.reset();
                AckResult::Done
            }
            (Command::Resume, state) => wrong(state),
            (Command::SetPose(_) | Command::SetParams(_), Running) => wrong(Running),
            (Command::SetPose(pose), _) => {
                if let Some(field) = [pose.x, pose.y, pose.theta]
                    .iter()
                    .position(|v| !v.is_finite())
                {
                    return refuse(CommandRefusal::OutOfRange(field as u8));
                }
                self.drive.set_pose(Pose {
                    x: f64::from(pose.x),
                    y: f64::from(pose.y),
                    theta: f64::from(pose.theta),
                });
                AckResult::Done
            }
            (Command::SetParams(params), _) => match self.drive.params().with_controller(&params) {
                Ok(params) => {
                    self.drive.set_params(params);
                    AckResult::Done
                }
                Err(error) => refuse(CommandRefusal::OutOfRange(error.index)),
            },
            (Command::SetTelemetryRate { hz }, _) if (1..=200).contains(&hz) => {
                self.config.telemetry_hz = hz;
                self.next_telemetry_ms = 0.0;
                AckResult::Done
            }
            (Command::SetTelemetryRate { .. }, _) => refuse(CommandRefusal::OutOfRange(0)),
            (Command::ClearMission, state @ (Running | Paused)) => wrong(state),
            (Command::ClearMission, _) => {
                self.receiver.clear();
                self.mission.clear();
                self.state = Empty;
                AckResult::Done
            }
            _ => refuse(CommandRefusal::WrongState(self.state)),
        }
    }

    /// Moves the link clock to `now` and simulates `robot_ms` more milliseconds of the robot:
    /// whole control periods of the drive while running, then the failsafe and telemetry.
    pub fn advance(&mut self, now: Millis, robot_ms: u64) {
        self.receiver.poll(now);
        let period_ms = (self.drive.params().period() * 1000.0).round().max(1.0) as u64;
        self.unsimulated_ms += robot_ms;
        while self.unsimulated_ms >= period_ms {
            self.unsimulated_ms -= period_ms;
            self.robot_ms += period_ms;
            if self.state == MissionState::Running {
                self.run_period();
            }
        }
        self.check_failsafe(now);
        let interval = 1000.0 / f64::from(self.config.telemetry_hz.clamp(1, 200));
        if (now as f64) >= self.next_telemetry_ms {
            self.next_telemetry_ms = (self.next_telemetry_ms + interval).max(now as f64);
            let telemetry = self.telemetry();
            self.queue(RobotMessage::Telemetry(telemetry));
        }
    }

    fn run_period(&mut self) {
        let report = self.drive.run_period(&self.mission);
        let mission_id = self.receiver.mission_id();
        let last = self.mission.len();
        for index in report.previous_target..report.target.min(last) {
            self.event(MissionEvent::WaypointReached {
                mission_id,
                index: index as u16,
            });
        }
        if report.completed {
            self.state = MissionState::Completed;
            self.event(MissionEvent::Completed { mission_id });
        } else if let Some(&target) = self.mission.get(report.target) {
            let (sin, cos) = report.pose.theta.sin_cos();
            let error = pose_error(&report.pose, cos, sin, target);
            if let Some(stall) = self.stall.observe(self.robot_ms, report.target, &error) {
                self.stalled(mission_id, stall);
            }
        }
        self.last_period = Some(report);
    }

    fn stalled(&mut self, mission_id: u32, stall: Stall) {
        self.drive.halt();
        self.state = MissionState::Stalled;
        tracing::warn!(
            target = stall.target,
            distance_mm = stall.distance,
            stalled_ms = stall.stalled_ms,
            "stalled: no progress toward the target"
        );
        self.event(MissionEvent::Stalled {
            mission_id,
            target: stall.target as u16,
            distance_mm: stall.distance as f32,
            stalled_ms: stall.stalled_ms as u32,
        });
    }

    fn check_failsafe(&mut self, now: Millis) {
        if self.state != MissionState::Running || self.failsafe.is_some() {
            return;
        }
        let Some(silent) = self.ground.silent_for(now) else {
            return;
        };
        if silent <= u64::from(self.config.failsafe_timeout_ms) {
            return;
        }
        let stopped = self.config.failsafe_action == FailsafeAction::Stop;
        if stopped {
            self.drive.halt();
            self.state = MissionState::Failsafe;
        }
        let event = MissionEvent::Failsafe {
            mission_id: self.receiver.mission_id(),
            silent_ms: silent as u32,
            stopped,
        };
        tracing::warn!(
            silent_ms = silent,
            stopped,
            "failsafe: ground station silent"
        );
        self.failsafe = Some(FailsafeReport {
            event,
            pending: true,
        });
        self.event(event);
    }

    fn telemetry(&self) -> Telemetry {
        let pose = self.drive.pose();
        let params = self.drive.params();
        let (command, steps) = match (&self.last_period, self.state) {
            (Some(report), MissionState::Running) => (report.command, report.steps),
            _ => Default::default(),
        };
        let step_velocity = params.step_size / 2.0 / params.period();
        let total = self.drive.steps();
        Telemetry {
            time_ms: self.robot_ms as u32,
            pose: waylink_protocol::Pose {
                x: pose.x as f32,
                y: pose.y as f32,
                theta: pose.theta as f32,
            },
            v_cmd: command.v as f32,
            omega_cmd: command.omega as f32,
            v_meas: (step_velocity * f64::from(steps[0] + steps[1])) as f32,
            omega_meas: (params.step_size / params.track_width / params.period()
                * f64::from(steps[0] - steps[1])) as f32,
            target_index: if self.mission.is_empty() {
                0
            } else {
                self.drive.target().min(self.mission.len()) as u16
            },
            mission_id: self.receiver.mission_id(),
            state: self.state,
            steps_right: total[0] as i32,
            steps_left: total[1] as i32,
        }
    }
}
