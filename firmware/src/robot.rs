//! The robot side of the protocol, sans-IO: what the robot does with the bytes of its link,
//! its 1 kHz stepper tick and its clock.
//!
//! A board (or the emulator) calls four methods:
//!
//! - [`Firmware::tick`] at every stepper tick (1 kHz): the control law at the first tick of
//!   each control period while a mission runs, and a step pulse per wheel when its
//!   accumulator says so, through [`Steppers`];
//! - [`Firmware::receive`] with the bytes the link delivered;
//! - [`Firmware::poll`] from the main loop: the staging timeout, the failsafe and the
//!   telemetry schedule;
//! - [`Firmware::transmit`] to hand queued frames to the link ([`LinkTx`]).
//!
//! `now` is the board's link clock in ms; the robot clock (telemetry `time_ms`, stall
//! timeout) counts ticks, so the emulator can run the control loop faster than the link.

use core::mem::MaybeUninit;

use heapless::Vec;
use waylink_protocol::liveness::DEFAULT_LINK_TIMEOUT_MS;
use waylink_protocol::mission::DEFAULT_STAGING_TIMEOUT_MS;
use waylink_protocol::{
    AckResult, Command, CommandDeduper, CommandRefusal, FailsafeSetting, FrameDecoder,
    FrameEncoder, GroundMessage, Liveness, MAX_FRAME_LEN, Millis, MissionEvent, MissionReceiver,
    MissionState, PROTOCOL_VERSION, RobotMessage, RunMetrics, Telemetry,
};

use crate::board::{BootIdSource, Direction, LinkTx, Steppers, Wheel};
use crate::clock::{RobotClock, TelemetrySchedule};
use crate::control::{Drive, PeriodReport, Pose, Stall, StallDetector};
use crate::metrics::TrackingMetrics;
use crate::params::{ParamError, RobotParams, StepRates};

/// Telemetry frames allowed to wait for the wire; older ones are dropped for newer.
const TELEMETRY_BACKLOG: usize = 4;
/// Frames of any kind allowed to wait for the wire; beyond, the least needed is dropped (see
/// [`Firmware::transmit`]).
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

pub use waylink_protocol::FailsafeAction;

/// Settings of the robot.
#[derive(Debug, Clone)]
pub struct FirmwareConfig {
    /// Robot and controller parameters.
    pub params: RobotParams,
    /// Dead-reckoned pose at boot.
    pub start_pose: Pose,
    /// Waypoints a mission may hold (at most the firmware's storage `N`).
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
}

impl Default for FirmwareConfig {
    /// The paper's robot at (200, 200, 0), 1024 waypoints, 50 Hz telemetry, a 3 s stop
    /// failsafe, a 5 s stall timeout, this protocol version.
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
        }
    }
}

/// A failsafe that fired and is reported again when the ground is heard from.
#[derive(Debug, Clone, Copy)]
struct FailsafeReport {
    event: MissionEvent,
    pending: bool,
}

/// The robot's firmware, with storage for missions of up to `N` waypoints (twice: the active
/// mission and one being received, 8 bytes a waypoint each).
pub struct Firmware<const N: usize> {
    config: FirmwareConfig,
    boot_id: u32,
    drive: Drive,
    step_rates: StepRates,
    receiver: MissionReceiver<N>,
    state: MissionState,
    deduper: CommandDeduper,
    encoder: FrameEncoder,
    /// The frame being handed to the link, kept so that no call begins by clearing it.
    frame: [u8; MAX_FRAME_LEN],
    decoder: FrameDecoder<GroundMessage>,
    ground: Liveness,
    outbox: Vec<RobotMessage, { OUTBOX_LIMIT + 1 }>,
    clock: RobotClock,
    phase: u32,
    period: Option<PeriodReport>,
    last_period: Option<PeriodReport>,
    metrics: TrackingMetrics,
    telemetry_schedule: TelemetrySchedule,
    failsafe: Option<FailsafeReport>,
    stall: StallDetector,
    last_stall: Option<Stall>,
    telemetry_dropped: u64,
    replies_dropped: u64,
}

impl<const N: usize> Firmware<N> {
    /// Boots the robot: no mission, the start pose, a boot id from `ids`, a `Hello` queued;
    /// or the first parameter of `config` out of its range, since a robot with, say, no ticks
    /// in a control period or a zero tick would never run its control law or its clocks.
    pub fn new(config: FirmwareConfig, ids: &mut impl BootIdSource) -> Result<Self, ParamError> {
        config.params.validate()?;
        let mut firmware = Self::built(config, ids);
        firmware.booted();
        Ok(firmware)
    }

    /// [`new`](Self::new), building the firmware in `slot` (a board's static) rather than
    /// returning it: a `Firmware<1024>` is about 24 KB, and a value returned, or returned in a
    /// `Result`, may be copied on the stack on its way to where it stays.
    pub fn new_in<'a>(
        slot: &'a mut MaybeUninit<Self>,
        config: FirmwareConfig,
        ids: &mut impl BootIdSource,
    ) -> Result<&'a mut Self, ParamError> {
        config.params.validate()?;
        let firmware = slot.write(Self::built(config, ids));
        firmware.booted();
        Ok(firmware)
    }

    /// The firmware as it boots, before its `Hello` is queued; `config` already checked.
    fn built(config: FirmwareConfig, ids: &mut impl BootIdSource) -> Self {
        Self {
            boot_id: ids.boot_id(),
            drive: Drive::new(config.params, config.start_pose),
            step_rates: StepRates::of(&config.params),
            receiver: MissionReceiver::new(config.capacity, DEFAULT_STAGING_TIMEOUT_MS),
            state: MissionState::Empty,
            deduper: CommandDeduper::new(),
            encoder: FrameEncoder::with_version(config.protocol_version),
            frame: [0; MAX_FRAME_LEN],
            decoder: FrameDecoder::with_version(config.protocol_version),
            ground: Liveness::new(config.failsafe_timeout_ms),
            outbox: Vec::new(),
            clock: RobotClock::new(config.params.tick * 1000.0),
            phase: 0,
            period: None,
            last_period: None,
            metrics: TrackingMetrics::without_path_distance(),
            telemetry_schedule: TelemetrySchedule::new(config.telemetry_hz),
            failsafe: None,
            stall: StallDetector::new(u64::from(config.stall_timeout_ms)),
            last_stall: None,
            telemetry_dropped: 0,
            replies_dropped: 0,
            config,
        }
    }

    /// Queues the `Hello` a boot begins with.
    fn booted(&mut self) {
        self.queue(self.hello());
    }

    /// This boot's id.
    pub fn boot_id(&self) -> u32 {
        self.boot_id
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

    /// Robot time since boot, ms: ticks × Δt.
    pub fn robot_ms(&self) -> u64 {
        self.clock.ms()
    }

    /// The parameters in use.
    pub fn params(&self) -> &RobotParams {
        self.drive.params()
    }

    /// The metrics of the current (or last) run so far.
    pub fn run_metrics(&self) -> RunMetrics {
        self.metrics.run_metrics()
    }

    /// The failsafe event of the current run, if the failsafe fired since its start.
    pub fn failsafe(&self) -> Option<MissionEvent> {
        self.failsafe.map(|report| report.event)
    }

    /// The stall that ended the last mission, if one did.
    pub fn last_stall(&self) -> Option<Stall> {
        self.last_stall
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
    /// answers queued for it, keeping events and telemetry (less the least needed of them if
    /// they fill the outbox), and introduces itself with a `Hello` ahead of them (as at boot,
    /// so the ground learns the boot id first).
    pub fn on_connect(&mut self) {
        self.decoder.reset();
        self.outbox
            .retain(|m| matches!(m, RobotMessage::Event(_) | RobotMessage::Telemetry(_)));
        if self.outbox.len() == OUTBOX_LIMIT
            && let Some((index, _)) = self.least_needed(false)
        {
            self.drop_queued(index);
        }
        let hello = self.hello();
        // Room is certain: the outbox holds fewer than OUTBOX_LIMIT entries.
        let _ = self.outbox.insert(0, hello);
    }

    fn hello(&self) -> RobotMessage {
        RobotMessage::Hello {
            protocol_version: self.config.protocol_version,
            boot_id: self.boot_id,
            waypoint_capacity: self.receiver.capacity(),
            mission: self.receiver.summary(self.state),
            params: self.drive.params().controller(),
            failsafe: FailsafeSetting {
                timeout_ms: self.config.failsafe_timeout_ms,
                action: self.config.failsafe_action,
            },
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
        if self.outbox.len() == OUTBOX_LIMIT {
            let incoming_telemetry = matches!(message, RobotMessage::Telemetry(_));
            // The incoming frame, the newest, goes itself if it is needed less than any
            // queued one; on a tie the oldest queued goes.
            match self.least_needed(incoming_telemetry) {
                Some((index, rank)) if rank <= keep_rank(&message, true) => {
                    self.drop_queued(index);
                }
                _ => {
                    self.count_dropped(&message);
                    return;
                }
            }
        }
        // Room is certain: the outbox holds fewer than OUTBOX_LIMIT entries.
        let _ = self.outbox.push(message);
    }

    /// The index and rank of the oldest of the least needed queued frames; the newest queued
    /// telemetry counts as such unless `incoming_telemetry` (a newer one is coming).
    fn least_needed(&self, incoming_telemetry: bool) -> Option<(usize, u8)> {
        let newest = if incoming_telemetry {
            None
        } else {
            self.outbox
                .iter()
                .rposition(|m| matches!(m, RobotMessage::Telemetry(_)))
        };
        (0..self.outbox.len())
            .map(|i| (i, keep_rank(&self.outbox[i], Some(i) == newest)))
            .min_by_key(|&(_, rank)| rank)
    }

    /// Drops the queued frame at `index`, counting it.
    fn drop_queued(&mut self, index: usize) {
        let dropped = self.outbox.remove(index);
        self.count_dropped(&dropped);
    }

    fn count_dropped(&mut self, message: &RobotMessage) {
        match message {
            RobotMessage::Telemetry(_) => self.telemetry_dropped += 1,
            _ => self.replies_dropped += 1,
        }
    }

    fn event(&mut self, event: MissionEvent) {
        self.queue(RobotMessage::Event(event));
    }

    /// Hands queued frames to `link`, oldest first, while it is ready.
    ///
    /// At most [`OUTBOX_LIMIT`] frames wait (at most 4 of them telemetry, the newest). When a
    /// flood of requests fills the outbox, the oldest of the least needed goes: older telemetry,
    /// then hello and heartbeat answers (the ground repeats those), then acks (the ground
    /// resends the command and gets the same answer) and the newest telemetry, events last;
    /// the frame to be queued is the newest, and goes itself if it is needed least.
    pub fn transmit(&mut self, link: &mut impl LinkTx) {
        while !self.outbox.is_empty() && link.ready() {
            let message = self.outbox.remove(0);
            // Every message fits a frame (the protocol's tests check each kind at its
            // largest); one that did not would be dropped, not sent torn.
            if let Ok(frame) = self.encoder.encode(&message, &mut self.frame) {
                link.send(frame);
            }
        }
    }

    /// Handles bytes received from the ground at link time `now`. Damaged frames are
    /// dropped (the decoder counts them).
    pub fn receive(&mut self, now: Millis, mut bytes: &[u8]) {
        while let Some(result) = self.decoder.decode_next(&mut bytes) {
            if let Ok(frame) = result {
                self.on_message(now, &frame.message);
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
                time_ms: self.robot_ms() as u32,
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
                if result == AckResult::Done
                    && matches!(command, Command::SetParams(_) | Command::ReportParams)
                {
                    self.queue(RobotMessage::Params(self.drive.params().controller()));
                }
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
        self.state = MissionState::Ready;
        self.drive.restart();
        self.period = None;
        self.last_period = None;
        let summary = self.receiver.summary(self.state);
        self.event(MissionEvent::Accepted {
            mission_id: summary.mission_id,
            count: summary.count,
            crc: summary.crc,
        });
    }

    /// Stands still: no motion pending, the next tick begins a new period.
    fn halt(&mut self) {
        self.drive.halt();
        self.phase = 0;
        self.period = None;
    }

    /// Halts at the end of a mission and queues a telemetry frame of the pose the robot
    /// stopped at, still in the state it drove in: the run's last sample. It goes out before
    /// the event that ends the mission, so the ground knows where the robot stands when it
    /// hears that the mission ended; the last scheduled frame can be a telemetry period old,
    /// and a next mission must not be checked against it.
    fn halt_at_end(&mut self) {
        self.halt();
        let telemetry = self.telemetry();
        self.queue(RobotMessage::Telemetry(telemetry));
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
                self.halt();
                self.last_period = None;
                self.state = Running;
                self.failsafe = None;
                self.last_stall = None;
                self.stall.reset();
                self.metrics = TrackingMetrics::without_path_distance();
                self.event(MissionEvent::Started { mission_id });
                AckResult::Done
            }
            (Command::Stop, Running | Paused) => {
                self.halt_at_end();
                self.state = Aborted;
                let metrics = self.run_metrics();
                self.event(MissionEvent::Aborted {
                    mission_id,
                    metrics,
                });
                AckResult::Done
            }
            (Command::Stop, _) => AckResult::Done,
            (Command::Pause, Running) => {
                self.halt();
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
            (Command::ReportParams, _) => AckResult::Done,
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
                    self.step_rates = StepRates::of(&params);
                    self.phase = 0;
                    AckResult::Done
                }
                Err(error) => refuse(CommandRefusal::OutOfRange(error.index)),
            },
            (Command::SetTelemetryRate { hz }, _) if (1..=200).contains(&hz) => {
                self.config.telemetry_hz = hz;
                self.telemetry_schedule = TelemetrySchedule::new(hz);
                AckResult::Done
            }
            (Command::SetTelemetryRate { .. }, _) => refuse(CommandRefusal::OutOfRange(0)),
            (Command::ClearMission, state @ (Running | Paused)) => wrong(state),
            (Command::ClearMission, _) => {
                self.receiver.clear();
                self.state = Empty;
                AckResult::Done
            }
            _ => refuse(CommandRefusal::WrongState(self.state)),
        }
    }

    /// One stepper tick (Δt, 1 ms for the paper's robot). While a mission runs: the control
    /// law at the period's first tick, then the steppers, with a pulse to `steppers` for
    /// each step.
    pub fn tick(&mut self, steppers: &mut impl Steppers) {
        self.clock.tick();
        if self.state != MissionState::Running {
            return;
        }
        if self.phase == 0 && !self.begin_period() {
            return;
        }
        let [right, left] = self.drive.tick();
        for (wheel, step) in [(Wheel::Right, right), (Wheel::Left, left)] {
            match step {
                1 => steppers.step(wheel, Direction::Forward),
                -1 => steppers.step(wheel, Direction::Backward),
                _ => {}
            }
        }
        if let Some(period) = self.period.as_mut() {
            period.steps[0] += right;
            period.steps[1] += left;
        }
        self.phase += 1;
        if self.phase >= self.drive.params().ticks_per_period {
            self.phase = 0;
            self.end_period();
        }
    }

    /// The controller's part of a period; false if the mission just completed.
    fn begin_period(&mut self) -> bool {
        let report = self.drive.begin_period(self.receiver.mission());
        let mission_id = self.receiver.mission_id();
        let last = self.receiver.mission().len();
        for index in report.previous_target..report.target.min(last) {
            self.event(MissionEvent::WaypointReached {
                mission_id,
                index: index as u16,
            });
        }
        if report.completed {
            self.halt_at_end();
            self.state = MissionState::Completed;
            let metrics = self.run_metrics();
            self.event(MissionEvent::Completed {
                mission_id,
                metrics,
            });
            return false;
        }
        self.period = Some(report);
        true
    }

    /// A period's last tick ran: its sample of the run metrics, and the stall watch.
    fn end_period(&mut self) {
        let Some(report) = self.period.take() else {
            return;
        };
        let v_meas = self.step_rates.linear(report.steps);
        let v_r = self.drive.params().v_r;
        let position = crate::Point {
            x: report.pose.x,
            y: report.pose.y,
        };
        let mission = self.receiver.mission();
        self.metrics.add(
            position,
            mission,
            report.target,
            report.applied.v,
            Some(v_meas),
            v_r,
        );
        self.last_period = Some(report);
        let Some(error) = report.error else {
            return;
        };
        let now_ms = self.robot_ms();
        if let Some(stall) = self.stall.observe(now_ms, report.target, &error) {
            self.stalled(stall);
        }
    }

    fn stalled(&mut self, stall: Stall) {
        self.halt_at_end();
        self.state = MissionState::Stalled;
        self.last_stall = Some(stall);
        let metrics = self.run_metrics();
        self.event(MissionEvent::Stalled {
            mission_id: self.receiver.mission_id(),
            target: stall.target as u16,
            distance_mm: stall.distance as f32,
            stalled_ms: stall.stalled_ms as u32,
            metrics,
        });
    }

    /// The link-clock side at `now`: drops an upload gone quiet, applies the failsafe, and
    /// queues telemetry when it is due.
    pub fn poll(&mut self, now: Millis) {
        self.receiver.poll(now);
        self.check_failsafe(now);
        if self.telemetry_schedule.poll(now) {
            let telemetry = self.telemetry();
            self.queue(RobotMessage::Telemetry(telemetry));
        }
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
            self.halt_at_end();
            self.state = MissionState::Failsafe;
        }
        let event = MissionEvent::Failsafe {
            mission_id: self.receiver.mission_id(),
            silent_ms: silent as u32,
            stopped,
            metrics: self.run_metrics(),
        };
        self.failsafe = Some(FailsafeReport {
            event,
            pending: true,
        });
        self.event(event);
    }

    fn telemetry(&self) -> Telemetry {
        let pose = self.drive.pose();
        let (command, steps) = match (&self.last_period, self.state) {
            (Some(report), MissionState::Running) => (report.applied, report.steps),
            _ => Default::default(),
        };
        let rates = self.step_rates;
        let total = self.drive.steps();
        let mission = self.receiver.mission();
        Telemetry {
            time_ms: self.robot_ms() as u32,
            pose: waylink_protocol::Pose {
                x: pose.x as f32,
                y: pose.y as f32,
                theta: pose.theta as f32,
            },
            v_cmd: command.v as f32,
            omega_cmd: command.omega as f32,
            v_meas: rates.linear(steps) as f32,
            omega_meas: rates.angular(steps) as f32,
            target_index: if mission.is_empty() {
                0
            } else {
                self.drive.target().min(mission.len()) as u16
            },
            mission_id: self.receiver.mission_id(),
            state: self.state,
            steps_right: total[0] as i32,
            steps_left: total[1] as i32,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::vec::Vec as StdVec;

    use waylink_protocol::{CHUNK_POINTS, mission_crc};

    use super::*;
    use crate::control::WheelCommand;

    /// A robot under test, with the link clock and the next command id.
    struct Rig {
        fw: Firmware<32>,
        now: Millis,
        next_id: u16,
    }

    /// Counts step pulses, forward positive, right and left.
    #[derive(Default)]
    struct Pulses([i32; 2]);

    impl Steppers for Pulses {
        fn step(&mut self, wheel: Wheel, direction: Direction) {
            let count = &mut self.0[match wheel {
                Wheel::Right => 0,
                Wheel::Left => 1,
            }];
            *count += match direction {
                Direction::Forward => 1,
                Direction::Backward => -1,
            };
        }
    }

    impl Rig {
        fn boot(config: FirmwareConfig) -> Self {
            Self {
                fw: Firmware::new(config, &mut || 7).unwrap(),
                now: 0,
                next_id: 1,
            }
        }

        /// Loads `points` as mission `id` as the ground uploads it, and forgets the replies.
        fn load(&mut self, id: u32, points: &[(f32, f32)]) {
            let points: StdVec<waylink_protocol::Point> = points
                .iter()
                .map(|&(x, y)| waylink_protocol::Point { x, y })
                .collect();
            let now = self.now;
            self.fw.on_message(
                now,
                &GroundMessage::MissionBegin {
                    mission_id: id,
                    count: points.len() as u16,
                    crc: mission_crc(&points),
                },
            );
            for (chunk, part) in points.chunks(CHUNK_POINTS).enumerate() {
                self.fw.on_message(
                    now,
                    &GroundMessage::MissionChunk {
                        mission_id: id,
                        chunk: chunk as u16,
                        points: heapless::Vec::from_slice(part).unwrap(),
                    },
                );
            }
            self.fw
                .on_message(now, &GroundMessage::MissionCommit { mission_id: id });
            assert_eq!(self.fw.state(), MissionState::Ready);
            self.take();
        }

        /// Sends `command` with a new id; the robot's answer.
        fn command(&mut self, command: Command) -> AckResult {
            let id = self.next_id;
            self.next_id += 1;
            self.fw
                .on_message(self.now, &GroundMessage::Command { id, command });
            self.fw
                .outbox
                .iter()
                .rev()
                .find_map(|m| match m {
                    RobotMessage::Ack {
                        id: answered,
                        result,
                    } if *answered == id => Some(*result),
                    _ => None,
                })
                .expect("an ack")
        }

        fn ticks(&mut self, count: usize, pulses: &mut Pulses) {
            for _ in 0..count {
                self.fw.tick(pulses);
            }
        }

        /// Everything queued, taken out.
        fn take(&mut self) -> StdVec<RobotMessage> {
            core::mem::take(&mut self.fw.outbox).into_iter().collect()
        }

        fn events(&mut self) -> StdVec<MissionEvent> {
            self.take()
                .into_iter()
                .filter_map(|m| match m {
                    RobotMessage::Event(event) => Some(event),
                    _ => None,
                })
                .collect()
        }
    }

    fn event(index: u16) -> RobotMessage {
        RobotMessage::Event(MissionEvent::WaypointReached {
            mission_id: 1,
            index,
        })
    }

    fn ack(id: u16) -> RobotMessage {
        RobotMessage::Ack {
            id,
            result: AckResult::Done,
        }
    }

    fn telemetry(fw: &Firmware<32>, time_ms: u32) -> RobotMessage {
        RobotMessage::Telemetry(Telemetry {
            time_ms,
            ..fw.telemetry()
        })
    }

    fn heartbeat(fw: &Firmware<32>) -> RobotMessage {
        RobotMessage::Heartbeat {
            echo_ms: 0,
            time_ms: 0,
            mission: fw.receiver.summary(fw.state),
        }
    }

    #[test]
    fn boots_with_its_boot_id_in_the_hello() {
        let mut rig = Rig::boot(FirmwareConfig::default());
        assert_eq!(rig.fw.boot_id(), 7);
        assert!(matches!(
            rig.take()[..],
            [RobotMessage::Hello { boot_id: 7, .. }]
        ));
    }

    #[test]
    fn a_full_outbox_drops_older_telemetry_then_answers_then_acks_and_events_last() {
        let mut rig = Rig::boot(FirmwareConfig::default());
        rig.take();
        for index in 0..60 {
            rig.fw.queue(event(index));
        }
        rig.fw.queue(ack(1));
        let beat = heartbeat(&rig.fw);
        rig.fw.queue(beat.clone());
        let (older, newest) = (telemetry(&rig.fw, 1), telemetry(&rig.fw, 2));
        rig.fw.queue(older.clone());
        rig.fw.queue(newest.clone());
        assert_eq!(rig.fw.outbox.len(), OUTBOX_LIMIT);
        assert_eq!(
            (rig.fw.telemetry_dropped(), rig.fw.replies_dropped()),
            (0, 0)
        );

        rig.fw.queue(ack(2));
        assert!(!rig.fw.outbox.contains(&older), "older telemetry first");
        assert_eq!(
            (rig.fw.telemetry_dropped(), rig.fw.replies_dropped()),
            (1, 0)
        );
        rig.fw.queue(ack(3));
        assert!(!rig.fw.outbox.contains(&beat), "then a heartbeat answer");
        assert_eq!(
            (rig.fw.telemetry_dropped(), rig.fw.replies_dropped()),
            (1, 1)
        );
        rig.fw.queue(ack(4));
        assert!(!rig.fw.outbox.contains(&ack(1)), "then the oldest ack");
        assert_eq!(rig.fw.replies_dropped(), 2);
        // An answer to a heartbeat is needed less than every queued frame: it goes itself.
        rig.fw.queue(beat.clone());
        assert!(!rig.fw.outbox.contains(&beat));
        assert_eq!(rig.fw.replies_dropped(), 3);
        // The newest telemetry counts as an ack, and is older than the acks left.
        rig.fw.queue(event(60));
        assert!(!rig.fw.outbox.contains(&newest));
        assert_eq!(
            (rig.fw.telemetry_dropped(), rig.fw.replies_dropped()),
            (2, 3)
        );
        for index in 61..64 {
            rig.fw.queue(event(index));
        }
        assert_eq!(rig.fw.replies_dropped(), 6);
        let queued = rig.take();
        assert_eq!(queued, (0..64).map(event).collect::<StdVec<_>>());
    }

    #[test]
    fn an_outbox_full_of_events_keeps_them_against_answers_and_telemetry() {
        let mut rig = Rig::boot(FirmwareConfig::default());
        rig.take();
        for index in 0..64 {
            rig.fw.queue(event(index));
        }
        rig.fw.queue(ack(1));
        let beat = heartbeat(&rig.fw);
        rig.fw.queue(beat);
        let sample = telemetry(&rig.fw, 5);
        rig.fw.queue(sample);
        assert_eq!(
            (rig.fw.telemetry_dropped(), rig.fw.replies_dropped()),
            (1, 2)
        );
        assert_eq!(rig.fw.outbox, (0..64).map(event).collect::<StdVec<_>>()[..]);
        // A new event pushes out the oldest.
        rig.fw.queue(event(64));
        assert_eq!(rig.fw.replies_dropped(), 3);
        assert_eq!(rig.take(), (1..65).map(event).collect::<StdVec<_>>());
    }

    #[test]
    fn a_new_connection_keeps_events_and_telemetry_behind_its_hello() {
        let mut rig = Rig::boot(FirmwareConfig::default());
        rig.take();
        let sample = telemetry(&rig.fw, 3);
        for message in [
            event(0),
            ack(1),
            sample.clone(),
            heartbeat(&rig.fw),
            event(1),
        ] {
            rig.fw.queue(message);
        }
        rig.fw.on_connect();
        let queued = rig.take();
        assert!(matches!(queued[0], RobotMessage::Hello { boot_id: 7, .. }));
        assert_eq!(queued[1..], [event(0), sample, event(1)]);
        assert_eq!(
            rig.fw.replies_dropped(),
            0,
            "answers are forgotten, not dropped"
        );
    }

    #[test]
    fn a_new_connection_with_a_full_outbox_makes_room_for_its_hello() {
        let mut rig = Rig::boot(FirmwareConfig::default());
        rig.take();
        for index in 0..64 {
            rig.fw.queue(event(index));
        }
        rig.fw.on_connect();
        assert_eq!(rig.fw.outbox.len(), OUTBOX_LIMIT);
        assert!(matches!(rig.fw.outbox[0], RobotMessage::Hello { .. }));
        assert_eq!(rig.fw.outbox[1], event(1), "the oldest event made room");
        assert_eq!(rig.fw.replies_dropped(), 1);
        // Still within the limit, and nothing is lost without being counted.
        rig.fw.queue(event(64));
        assert_eq!(rig.fw.outbox.len(), OUTBOX_LIMIT);
        assert_eq!(rig.fw.outbox.last(), Some(&event(64)));
        assert_eq!(rig.fw.replies_dropped(), 2);
    }

    #[test]
    fn at_most_four_telemetry_frames_wait_the_newest() {
        let mut rig = Rig::boot(FirmwareConfig::default());
        rig.take();
        let mut pulses = Pulses::default();
        for n in 0..10 {
            rig.ticks(20, &mut pulses);
            rig.fw.poll(n * 20);
        }
        let times: StdVec<u32> = rig
            .take()
            .into_iter()
            .map(|m| match m {
                RobotMessage::Telemetry(t) => t.time_ms,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(times, [140, 160, 180, 200]);
        assert_eq!(rig.fw.telemetry_dropped(), 6);
        assert_eq!(rig.fw.replies_dropped(), 0);
    }

    /// Straight along +x from the origin.
    const LINE: [(f32, f32); 2] = [(0.0, 0.0), (1000.0, 0.0)];

    fn at_origin() -> FirmwareConfig {
        FirmwareConfig {
            start_pose: Pose::default(),
            ..FirmwareConfig::default()
        }
    }

    #[test]
    fn pausing_mid_period_discards_the_period_and_the_pending_motion() {
        let mut rig = Rig::boot(at_origin());
        rig.load(1, &LINE);
        assert_eq!(rig.command(Command::Start), AckResult::Done);
        let mut pulses = Pulses::default();
        rig.ticks(7, &mut pulses);
        assert_eq!(rig.fw.metrics.samples(), 1);
        assert_eq!(rig.fw.phase, 2);
        assert_eq!(rig.command(Command::Pause), AckResult::Done);
        assert_eq!((rig.fw.phase, rig.fw.period), (0, None));
        let paused_at = rig.fw.pose();
        rig.ticks(20, &mut pulses);
        assert_eq!(rig.fw.pose(), paused_at);
        assert_eq!(
            rig.fw.metrics.samples(),
            1,
            "the paused period is not sampled"
        );
        // New parameters while paused drive the periods after the resume.
        let mut params = rig.fw.params().controller();
        params.v_max = 20.0;
        assert_eq!(rig.command(Command::SetParams(params)), AckResult::Done);
        assert_eq!(rig.take().last(), Some(&RobotMessage::Params(params)));
        assert_eq!(rig.command(Command::Resume), AckResult::Done);
        rig.ticks(1, &mut pulses);
        assert_eq!(rig.fw.phase, 1, "a new period began at the first tick");
        let period = rig.fw.period.unwrap();
        assert_eq!(
            period.applied,
            WheelCommand::default(),
            "the pipeline was emptied"
        );
        assert_eq!(period.command.v, 20.0);
        rig.ticks(4, &mut pulses);
        assert_eq!(rig.fw.metrics.samples(), 2);
        assert_eq!(rig.fw.pose(), paused_at, "no motion was pending");
        rig.ticks(5, &mut pulses);
        assert_eq!(rig.fw.last_period.unwrap().applied.v, 20.0);
    }

    #[test]
    fn new_parameters_rate_the_measured_turn() {
        // A wider track turns the robot less per step: the telemetry's measured turn rate
        // follows the parameters set.
        let mut rig = Rig::boot(at_origin());
        rig.load(4, &[(0.0, 0.0), (-300.0, 1.0)]);
        let mut params = rig.fw.params().controller();
        params.track_width = 60.0;
        assert_eq!(rig.command(Command::SetParams(params)), AckResult::Done);
        assert_eq!(rig.command(Command::Start), AckResult::Done);
        let mut pulses = Pulses::default();
        let mut turned = false;
        for _ in 0..200 {
            rig.ticks(5, &mut pulses);
            let t = rig.fw.telemetry();
            let steps = rig.fw.last_period.unwrap().steps;
            let omega = 0.13 / 60.0 / 0.005 * f64::from(steps[0] - steps[1]);
            assert!(
                (f64::from(t.omega_meas) - omega).abs() < 1e-5,
                "{t:?} {steps:?}"
            );
            turned |= steps[0] != steps[1];
        }
        assert!(turned);
    }

    #[test]
    fn telemetry_reports_the_last_completed_period_and_the_totals() {
        // The target is behind: the robot pivots (wheels opposite), then drives off.
        let path = [(0.0, 0.0), (-300.0, 1.0)];
        let mut rig = Rig::boot(at_origin());
        rig.load(4, &path);
        let before = rig.fw.telemetry();
        assert_eq!(
            (before.v_cmd, before.v_meas, before.target_index),
            (0.0, 0.0, 1)
        );
        assert_eq!(rig.command(Command::Start), AckResult::Done);
        let mission = rig.fw.mission().to_vec();
        let mut model = Drive::new(RobotParams::default(), Pose::default());
        let (mut last, mut turning, mut driving, mut backward) = (None, false, false, false);
        for _ in 0..1200 {
            let expected: PeriodReport = model.run_period(&mission[..]);
            assert!(!expected.completed);
            let mut pulses = Pulses::default();
            for tick in 0..5 {
                rig.fw.tick(&mut pulses);
                backward |= pulses.0.iter().any(|&count| count < 0);
                let report = if tick == 4 { Some(expected) } else { last };
                let t = rig.fw.telemetry();
                let (command, steps) = report.map_or(Default::default(), |r| (r.applied, r.steps));
                let (sum, difference) = (
                    f64::from(steps[0] + steps[1]),
                    f64::from(steps[0] - steps[1]),
                );
                assert_eq!(
                    (t.v_cmd, t.omega_cmd),
                    (command.v as f32, command.omega as f32)
                );
                assert!(
                    (f64::from(t.v_meas) - 13.0 * sum).abs() < 1e-4,
                    "{t:?} {steps:?}"
                );
                let omega = 0.13 / 54.0 / 0.005 * difference;
                assert!(
                    (f64::from(t.omega_meas) - omega).abs() < 1e-5,
                    "{t:?} {steps:?}"
                );
                assert_eq!(t.target_index, 1);
                assert_eq!(t.state, MissionState::Running);
                assert_eq!(t.mission_id, 4);
            }
            assert_eq!(pulses.0, expected.steps, "the period's pulses");
            let t = rig.fw.telemetry();
            let pose = model.pose();
            assert_eq!(
                (t.pose.x, t.pose.y, t.pose.theta),
                (pose.x as f32, pose.y as f32, pose.theta as f32)
            );
            let total = model.steps();
            assert_eq!(
                (t.steps_right, t.steps_left),
                (total[0] as i32, total[1] as i32)
            );
            turning |= expected.steps[0] != expected.steps[1];
            driving |= expected.steps[0] + expected.steps[1] != 0;
            last = Some(expected);
        }
        assert!(
            turning && driving && backward,
            "{turning} {driving} {backward}"
        );
        // Paused, the robot reports no command and no motion.
        assert_eq!(rig.command(Command::Pause), AckResult::Done);
        let t = rig.fw.telemetry();
        assert_eq!(
            (t.v_cmd, t.omega_cmd, t.v_meas, t.omega_meas),
            (0.0, 0.0, 0.0, 0.0)
        );
        assert_eq!(t.state, MissionState::Paused);
    }

    #[test]
    fn every_step_is_a_pulse_in_its_direction() {
        let mut rig = Rig::boot(at_origin());
        rig.load(1, &[(0.0, 0.0), (-300.0, 1.0)]);
        assert_eq!(rig.command(Command::Start), AckResult::Done);
        let mut pulses = Pulses::default();
        let mut backward = false;
        for _ in 0..2000 {
            let before = pulses.0;
            rig.fw.tick(&mut pulses);
            backward |= pulses.0[1] < before[1];
        }
        let total = rig.fw.drive.steps();
        assert_eq!(pulses.0, [total[0] as i32, total[1] as i32]);
        assert!(backward && total[0] > 0, "{total:?}");
    }

    #[test]
    fn the_metrics_sample_each_period_as_computed_by_hand() {
        // From 3 mm beside the line, heading along it: with k2 = k3 = 0 the robot drives
        // straight (ω = 0), 3 mm off the line throughout. Its target (30, 0) starts at
        // √909 = 30.15 mm; d_T = 29.9 mm.
        let params = RobotParams {
            k2: 0.0,
            k3: 0.0,
            d_t: 29.9,
            ..RobotParams::default()
        };
        let mut rig = Rig::boot(FirmwareConfig {
            params,
            start_pose: Pose {
                x: 0.0,
                y: 3.0,
                theta: 0.0,
            },
            ..FirmwareConfig::default()
        });
        rig.load(2, &[(0.0, 0.0), (30.0, 0.0)]);
        assert_eq!(rig.command(Command::Start), AckResult::Done);
        rig.take();
        let mut pulses = Pulses::default();
        // Period 1 at (0, 3) drives the empty pipeline: no steps. Its command, at (0, 3):
        // v = v_r·cos θ_e + k1·x_e = 40·30/√909 + 0.0247·30 = 40.54 mm/s, Δθ = 2v/d_w·T =
        // 1.56 β per wheel. Period 2 applies it: one step each, to (0.13, 3). Period 3
        // applies period 2's command, the same (also from (0, 3)): 0.56 β + 1.56 β, two
        // steps each, to (0.39, 3), within d_T of the target (29.76 mm): period 4 completes.
        rig.ticks(15, &mut pulses);
        assert_eq!(pulses.0, [3, 3]);
        assert_eq!(rig.fw.state(), MissionState::Running);
        rig.ticks(1, &mut pulses);
        assert_eq!(rig.fw.state(), MissionState::Completed);
        assert_eq!(rig.fw.pose().x, 0.39);
        assert_eq!(rig.fw.pose().y, 3.0);
        let v = 40.0 * 30.0 / 909f64.sqrt() + 0.0247 * 30.0;
        let metrics = rig.fw.run_metrics();
        assert_eq!(metrics.samples, 3);
        assert_eq!(metrics.avg_cross_track_error_mm, 3.0);
        assert_eq!(metrics.max_cross_track_error_mm, 3.0);
        // |v_cmd − v_r|: 40 (nothing applied yet), then |v − 40| twice.
        let velocity = (40.0 + 2.0 * (v - 40.0)) / 3.0;
        assert!(
            (metrics.avg_velocity_error_mm_s - velocity).abs() < 1e-9,
            "{metrics:?}"
        );
        // Measured, 0.065 mm a step over 5 ms: 0, then 2 steps (26 mm/s), then 4 (52 mm/s).
        let measured = (40.0 + 14.0 + 12.0) / 3.0;
        assert!(
            (metrics.avg_measured_velocity_error_mm_s - measured).abs() < 1e-9,
            "{metrics:?}"
        );
        assert_eq!(
            rig.events(),
            [
                MissionEvent::WaypointReached {
                    mission_id: 2,
                    index: 1
                },
                MissionEvent::Completed {
                    mission_id: 2,
                    metrics
                }
            ]
        );
        // Once complete, the target index stays at the mission's length.
        assert_eq!(rig.fw.telemetry().target_index, 2);
    }

    /// The frames that end a mission, in order: telemetry first, with the pose the robot
    /// stopped at, still in the state it drove in, then the event (and the ack, for a stop).
    fn ending(frames: &[RobotMessage], fw: &Firmware<32>) -> Option<MissionEvent> {
        let at = frames
            .iter()
            .position(|m| matches!(m, RobotMessage::Event(e) if !matches!(e, MissionEvent::WaypointReached { .. })))?;
        let RobotMessage::Event(event) = frames[at] else {
            unreachable!()
        };
        match frames[..at].last() {
            Some(RobotMessage::Telemetry(t)) => {
                let pose = fw.pose();
                assert_eq!(
                    [t.pose.x, t.pose.y, t.pose.theta],
                    [pose.x as f32, pose.y as f32, pose.theta as f32],
                    "the telemetry has the standing pose"
                );
                assert_eq!(t.time_ms, fw.robot_ms() as u32);
                assert_eq!(t.state, MissionState::Running);
            }
            other => panic!("{other:?} before {event:?}, not telemetry"),
        }
        Some(event)
    }

    #[test]
    fn a_mission_ends_with_telemetry_of_the_standing_pose_then_its_event() {
        let mut rig = running(at_origin());
        let mut pulses = Pulses::default();
        let mut frames = StdVec::new();
        for _ in 0..200_000 {
            rig.ticks(1, &mut pulses);
            frames.extend(rig.take());
            if rig.fw.state() != MissionState::Running {
                break;
            }
        }
        assert_eq!(rig.fw.state(), MissionState::Completed);
        assert!(matches!(
            ending(&frames, &rig.fw),
            Some(MissionEvent::Completed { .. })
        ));

        let mut rig = running(at_origin());
        rig.ticks(1_000, &mut pulses);
        rig.take();
        assert_eq!(rig.command(Command::Stop), AckResult::Done);
        assert!(rig.fw.pose().x > 0.0, "it had moved");
        assert!(matches!(
            ending(&rig.take(), &rig.fw),
            Some(MissionEvent::Aborted { .. })
        ));
    }

    #[test]
    fn other_tick_and_period_lengths_set_the_robot_clock_and_the_sampling() {
        // Δt = 0.5 ms, 10 ticks a period: the same 5 ms period as the paper's.
        let params = RobotParams {
            tick: 0.0005,
            ticks_per_period: 10,
            command_delay: 0,
            ..RobotParams::default()
        };
        let mut rig = Rig::boot(FirmwareConfig {
            params,
            ..at_origin()
        });
        rig.load(1, &LINE);
        assert_eq!(rig.command(Command::Start), AckResult::Done);
        let mut pulses = Pulses::default();
        rig.ticks(9, &mut pulses);
        assert_eq!(rig.fw.robot_ms(), 4, "9 ticks of 0.5 ms");
        assert_eq!(rig.fw.metrics.samples(), 0);
        rig.ticks(1, &mut pulses);
        assert_eq!(rig.fw.robot_ms(), 5);
        assert_eq!(rig.fw.metrics.samples(), 1);
        let steps = rig.fw.last_period.unwrap().steps;
        assert_eq!(steps, pulses.0);
        assert!(steps[0] > 0);
        let t = rig.fw.telemetry();
        assert_eq!(t.time_ms, 5);
        assert!((f64::from(t.v_meas) - 13.0 * f64::from(steps[0] + steps[1])).abs() < 1e-4);
        rig.ticks(10, &mut pulses);
        assert_eq!(rig.fw.metrics.samples(), 2);
    }

    /// A robot running [`LINE`], last heard from at link time 0.
    fn running(config: FirmwareConfig) -> Rig {
        let mut rig = Rig::boot(config);
        rig.load(3, &LINE);
        assert_eq!(rig.command(Command::Start), AckResult::Done);
        rig.take();
        rig
    }

    fn failsafes(events: &[MissionEvent]) -> StdVec<(u32, bool)> {
        events
            .iter()
            .filter_map(|e| match *e {
                MissionEvent::Failsafe {
                    silent_ms, stopped, ..
                } => Some((silent_ms, stopped)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_failsafe_needs_more_than_the_timeout_of_silence_and_is_reported_again_once() {
        let mut rig = running(at_origin());
        let mut pulses = Pulses::default();
        rig.ticks(50, &mut pulses);
        rig.fw.poll(3000);
        assert_eq!(
            rig.fw.state(),
            MissionState::Running,
            "silent for exactly the timeout"
        );
        rig.fw.poll(3001);
        assert_eq!(rig.fw.state(), MissionState::Failsafe);
        assert_eq!((rig.fw.phase, rig.fw.period), (0, None));
        let events = rig.events();
        assert_eq!(failsafes(&events), [(3001, true)]);
        assert!(matches!(
            events[..],
            [MissionEvent::Failsafe { mission_id: 3, metrics, .. }] if metrics == rig.fw.run_metrics()
                && metrics.samples == 10
        ));
        rig.fw.poll(9000);
        assert_eq!(rig.events(), []);
        // Heard again: the event is sent once more, then not again.
        rig.fw
            .on_message(9000, &GroundMessage::Heartbeat { time_ms: 1 });
        assert_eq!(failsafes(&rig.events()), [(3001, true)]);
        rig.fw
            .on_message(9001, &GroundMessage::Heartbeat { time_ms: 2 });
        assert_eq!(rig.events(), []);
    }

    #[test]
    fn a_failsafe_that_carries_on_fires_once() {
        let mut rig = running(FirmwareConfig {
            failsafe_action: FailsafeAction::Continue,
            ..at_origin()
        });
        let mut pulses = Pulses::default();
        for now in (1000..8000).step_by(500) {
            rig.ticks(500, &mut pulses);
            rig.fw.poll(now);
        }
        assert_eq!(rig.fw.state(), MissionState::Running);
        assert_eq!(failsafes(&rig.events()), [(3500, false)]);
        assert!(rig.fw.pose().x > 200.0, "{:?}", rig.fw.pose());
    }

    #[test]
    fn a_robot_that_is_not_driving_has_no_failsafe() {
        let mut rig = Rig::boot(at_origin());
        rig.load(1, &LINE);
        rig.fw
            .on_message(0, &GroundMessage::Heartbeat { time_ms: 0 });
        rig.fw.poll(60_000);
        assert_eq!(rig.fw.state(), MissionState::Ready);
        assert_eq!(failsafes(&rig.events()), []);
    }
}
