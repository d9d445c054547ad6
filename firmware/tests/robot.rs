//! The firmware against a ground station made of the protocol crate's state machines,
//! millisecond by millisecond over a direct in-memory link.

use waylink_firmware::{FailsafeAction, Firmware, FirmwareConfig, LinkTx};
use waylink_protocol::*;

/// The robot under test: room for 1024 waypoints.
type Robot = Firmware<1024>;

/// Boots a robot with boot id 1.
fn boot(config: FirmwareConfig) -> Box<Robot> {
    boot_with_id(config, 1)
}

fn boot_with_id(config: FirmwareConfig, boot_id: u32) -> Box<Robot> {
    Box::new(Firmware::new(config, &mut || boot_id).unwrap())
}

/// A link that takes one frame.
#[derive(Default)]
struct OneFrame(Option<Vec<u8>>);

impl LinkTx for OneFrame {
    fn ready(&mut self) -> bool {
        self.0.is_none()
    }

    fn send(&mut self, frame: &[u8]) {
        self.0 = Some(frame.to_vec());
    }
}

/// How a host drives the firmware, as the emulator does.
trait Host {
    /// `robot_ms` ticks of 1 ms, then the link-clock timers at `now`.
    fn advance(&mut self, now: u64, robot_ms: u64);
    /// The next queued frame, encoded.
    fn poll_transmit(&mut self) -> Option<Vec<u8>>;
}

impl Host for Robot {
    fn advance(&mut self, now: u64, robot_ms: u64) {
        for _ in 0..robot_ms {
            self.tick(&mut ());
        }
        self.poll(now);
    }

    fn poll_transmit(&mut self) -> Option<Vec<u8>> {
        let mut link = OneFrame::default();
        self.transmit(&mut link);
        link.0
    }
}

/// The paper's rectangle.
fn rectangle() -> Vec<waylink_firmware::Point> {
    [
        (200.0, 200.0),
        (600.0, 200.0),
        (600.0, 500.0),
        (200.0, 500.0),
        (200.0, 200.0),
    ]
    .map(|(x, y)| waylink_firmware::Point { x, y })
    .to_vec()
}

/// Our trapezoid.
fn trapezoid() -> Vec<waylink_firmware::Point> {
    [
        (200.0, 200.0),
        (800.0, 200.0),
        (650.0, 500.0),
        (350.0, 500.0),
        (200.0, 200.0),
    ]
    .map(|(x, y)| waylink_firmware::Point { x, y })
    .to_vec()
}

struct Ground {
    encoder: FrameEncoder,
    decoder: FrameDecoder<RobotMessage>,
    uploader: MissionUploader,
    commands: CommandClient,
    received: Vec<RobotMessage>,
    outcomes: Vec<(Command, CommandOutcome)>,
    heartbeat: HeartbeatSchedule,
    now: u64,
    silent: bool,
}

impl Ground {
    fn new() -> Self {
        Self {
            encoder: FrameEncoder::new(),
            decoder: FrameDecoder::new(),
            uploader: MissionUploader::new(UploadConfig::default()),
            commands: CommandClient::new(RetryPolicy::default(), 1),
            received: Vec::new(),
            outcomes: Vec::new(),
            heartbeat: HeartbeatSchedule::new(1000),
            now: 0,
            silent: false,
        }
    }

    fn send(&mut self, robot: &mut Robot, message: &GroundMessage) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let frame = self.encoder.encode(message, &mut buf).unwrap();
        robot.receive(self.now, frame);
    }

    /// One millisecond of link and robot time.
    fn step(&mut self, robot: &mut Robot) {
        let now = self.now;
        let mut outgoing = Vec::new();
        if self.heartbeat.poll(now) {
            outgoing.push(GroundMessage::Heartbeat {
                time_ms: now as u32,
            });
        }
        while let Some(m) = self.uploader.poll_transmit(now) {
            outgoing.push(m);
        }
        while let Some(m) = self.commands.poll_transmit(now) {
            outgoing.push(m);
        }
        if !self.silent {
            for m in &outgoing {
                self.send(robot, m);
            }
        }
        robot.advance(now, 1);
        while let Some(frame) = robot.poll_transmit() {
            let mut input = &frame[..];
            while let Some(Ok(f)) = self.decoder.decode_next(&mut input) {
                if self.silent {
                    continue;
                }
                self.uploader.on_message(now, &f.message);
                self.commands.on_message(now, &f.message);
                self.received.push(f.message);
            }
        }
        while let Some((_, command, outcome)) = self.commands.poll_outcome() {
            self.outcomes.push((command, outcome));
        }
        self.now += 1;
    }

    fn run_until(
        &mut self,
        robot: &mut Robot,
        limit_ms: u64,
        mut done: impl FnMut(&Self, &Robot) -> bool,
    ) {
        let deadline = self.now + limit_ms;
        while !done(self, robot) {
            assert!(
                self.now < deadline,
                "condition not met within {limit_ms} ms"
            );
            self.step(robot);
        }
    }

    fn command(&mut self, robot: &mut Robot, command: Command) -> CommandOutcome {
        let before = self.outcomes.len();
        self.commands.submit(command).unwrap();
        self.run_until(robot, 5000, |g, _| g.outcomes.len() > before);
        self.outcomes[before].1
    }

    fn upload(
        &mut self,
        robot: &mut Robot,
        id: u32,
        points: &[waylink_firmware::Point],
    ) -> UploadStatus {
        let points = points
            .iter()
            .map(|p| Point {
                x: p.x as f32,
                y: p.y as f32,
            })
            .collect();
        self.uploader.start(self.now, id, points, 1024);
        self.run_until(robot, 10_000, |g, _| {
            !matches!(g.uploader.status(), UploadStatus::Uploading { .. })
        });
        self.uploader.status()
    }

    fn events(&self) -> Vec<MissionEvent> {
        self.received
            .iter()
            .filter_map(|m| {
                if let RobotMessage::Event(e) = m {
                    Some(*e)
                } else {
                    None
                }
            })
            .collect()
    }
}

/// A robot of the default configuration driving the rectangle as mission 1.
fn running_rectangle() -> (Box<Robot>, Ground) {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    ground.upload(&mut robot, 1, &rectangle());
    assert_eq!(ground.command(&mut robot, Command::Start), DONE);
    (robot, ground)
}

const DONE: CommandOutcome = CommandOutcome::Answered(AckResult::Done);

fn refused(reason: CommandRefusal) -> CommandOutcome {
    CommandOutcome::Answered(AckResult::Refused(reason))
}

#[test]
fn boots_with_a_hello_and_answers_the_handshake() {
    let config = FirmwareConfig {
        failsafe_timeout_ms: 1500,
        failsafe_action: FailsafeAction::Continue,
        ..FirmwareConfig::default()
    };
    let mut robot = boot_with_id(config, 77);
    let mut ground = Ground::new();
    ground.step(&mut robot);
    ground.send(
        &mut robot,
        &GroundMessage::Hello {
            protocol_version: PROTOCOL_VERSION,
        },
    );
    ground.step(&mut robot);
    let hellos: Vec<_> = ground
        .received
        .iter()
        .filter(|m| matches!(m, RobotMessage::Hello { .. }))
        .collect();
    assert_eq!(hellos.len(), 2);
    let RobotMessage::Hello {
        protocol_version,
        boot_id,
        waypoint_capacity,
        mission,
        params,
        failsafe,
    } = hellos[1]
    else {
        unreachable!()
    };
    assert_eq!(
        (*protocol_version, *boot_id, *waypoint_capacity),
        (PROTOCOL_VERSION, 77, 1024)
    );
    assert_eq!(mission.state, MissionState::Empty);
    assert_eq!(*params, robot.params().controller());
    assert_eq!(
        *failsafe,
        FailsafeSetting {
            timeout_ms: 1500,
            action: FailsafeAction::Continue
        }
    );
}

#[test]
fn heartbeats_are_echoed_with_the_mission_summary() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    ground.upload(&mut robot, 5, &rectangle());
    ground.send(&mut robot, &GroundMessage::Heartbeat { time_ms: 4242 });
    ground.step(&mut robot);
    let beat = ground.received.iter().rev().find_map(|m| match m {
        RobotMessage::Heartbeat {
            echo_ms, mission, ..
        } => Some((*echo_ms, *mission)),
        _ => None,
    });
    let (echo, mission) = beat.unwrap();
    assert_eq!(echo, 4242);
    assert_eq!(
        (mission.mission_id, mission.count, mission.state),
        (5, 5, MissionState::Ready)
    );
    assert_eq!(mission.crc, 0x37ab_c494);
}

#[test]
fn a_rectangle_mission_runs_to_completion_with_every_event() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    assert!(matches!(
        ground.upload(&mut robot, 9, &rectangle()),
        UploadStatus::Completed { mission_id: 9, .. }
    ));
    assert_eq!(robot.state(), MissionState::Ready);
    assert_eq!(ground.command(&mut robot, Command::Start), DONE);
    ground.run_until(&mut robot, 60_000, |_, r| {
        r.state() == MissionState::Completed
    });
    let events = ground.events();
    let expected = [
        MissionEvent::Accepted {
            mission_id: 9,
            count: 5,
            crc: mission_crc(robot.mission()),
        },
        MissionEvent::Started { mission_id: 9 },
        MissionEvent::WaypointReached {
            mission_id: 9,
            index: 1,
        },
        MissionEvent::WaypointReached {
            mission_id: 9,
            index: 2,
        },
        MissionEvent::WaypointReached {
            mission_id: 9,
            index: 3,
        },
        MissionEvent::WaypointReached {
            mission_id: 9,
            index: 4,
        },
        MissionEvent::Completed {
            mission_id: 9,
            metrics: robot.run_metrics(),
        },
    ];
    assert_eq!(events, expected);
    // One sample of the metrics per control period driven: 34.335 s of 5 ms periods, less
    // the completing one (the simulator's count; the end-to-end tests compare the figures).
    let metrics = robot.run_metrics();
    assert_eq!(metrics.samples, 6867);
    assert!(
        (4.0..4.7).contains(&metrics.avg_cross_track_error_mm),
        "{metrics:?}"
    );
    assert!(metrics.max_cross_track_error_mm >= metrics.avg_cross_track_error_mm);
    // The run takes as long as the simulator says (34.3 s), in robot time.
    assert!(
        (34_000..35_000).contains(&robot.robot_ms()),
        "{}",
        robot.robot_ms()
    );
    let pose = robot.pose();
    assert!(
        (pose.x - 200.0).hypot(pose.y - 200.0) < 30.0,
        "stops about d_T short of the end: {pose:?}"
    );
}

#[test]
fn telemetry_flows_at_the_configured_rate_and_carries_the_run() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    ground.upload(&mut robot, 3, &rectangle());
    ground.command(&mut robot, Command::Start);
    let before = ground.received.len();
    let start = ground.now;
    ground.run_until(&mut robot, 2000, |g, _| g.now >= start + 1000);
    let samples: Vec<Telemetry> = ground.received[before..]
        .iter()
        .filter_map(|m| {
            if let RobotMessage::Telemetry(t) = m {
                Some(*t)
            } else {
                None
            }
        })
        .collect();
    assert!(
        (49..=51).contains(&samples.len()),
        "{} samples in 1 s",
        samples.len()
    );
    let last = samples.last().unwrap();
    assert_eq!(
        (last.mission_id, last.state, last.target_index),
        (3, MissionState::Running, 1)
    );
    assert!(last.pose.x > 220.0 && last.v_cmd > 39.0);
    assert!(last.steps_right > 250);
    assert_eq!(
        ground.command(&mut robot, Command::SetTelemetryRate { hz: 200 }),
        DONE
    );
    let before = ground.received.len();
    let start = ground.now;
    ground.run_until(&mut robot, 2000, |g, _| g.now >= start + 1000);
    let count = ground.received[before..]
        .iter()
        .filter(|m| matches!(m, RobotMessage::Telemetry(_)))
        .count();
    assert!(
        (199..=201).contains(&count),
        "{count} samples in 1 s at 200 Hz"
    );
    assert_eq!(
        ground.command(&mut robot, Command::SetTelemetryRate { hz: 500 }),
        refused(CommandRefusal::OutOfRange(0))
    );
}

#[test]
fn commands_follow_the_mission_state() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    assert_eq!(
        ground.command(&mut robot, Command::Start),
        refused(CommandRefusal::NoMission)
    );
    assert_eq!(
        ground.command(&mut robot, Command::Pause),
        refused(CommandRefusal::WrongState(MissionState::Empty))
    );
    assert_eq!(ground.command(&mut robot, Command::Stop), DONE);
    ground.upload(&mut robot, 1, &rectangle());
    assert_eq!(ground.command(&mut robot, Command::Start), DONE);
    assert_eq!(
        ground.command(&mut robot, Command::Start),
        refused(CommandRefusal::WrongState(MissionState::Running))
    );
    let pose = waylink_protocol::Pose {
        x: 0.0,
        y: 0.0,
        theta: 0.0,
    };
    assert_eq!(
        ground.command(&mut robot, Command::SetPose(pose)),
        refused(CommandRefusal::WrongState(MissionState::Running))
    );
    assert_eq!(ground.command(&mut robot, Command::Pause), DONE);
    let paused_at = robot.pose();
    ground.run_until(&mut robot, 2000, |g, _| g.now % 1000 == 0);
    assert_eq!(robot.pose(), paused_at, "a paused robot stands still");
    assert_eq!(
        ground.command(&mut robot, Command::ClearMission),
        refused(CommandRefusal::WrongState(MissionState::Paused))
    );
    assert_eq!(ground.command(&mut robot, Command::Resume), DONE);
    let resumed = ground.now;
    ground.run_until(&mut robot, 200, |g, _| g.now >= resumed + 100);
    assert_eq!(ground.command(&mut robot, Command::Stop), DONE);
    assert_eq!(robot.state(), MissionState::Aborted);
    let aborted = ground.events().into_iter().find_map(|e| match e {
        MissionEvent::Aborted { metrics, .. } => Some(metrics),
        _ => None,
    });
    assert!(
        aborted.is_some_and(|m| m.samples > 0 && m == robot.run_metrics()),
        "{aborted:?}"
    );
    let mut params = robot.params().controller();
    params.v_max = 500.0;
    assert_eq!(
        ground.command(&mut robot, Command::SetParams(params)),
        refused(CommandRefusal::OutOfRange(5))
    );
    params.v_max = 60.0;
    assert_eq!(ground.command(&mut robot, Command::SetParams(params)), DONE);
    assert_eq!(robot.params().v_max, 60.0);
    // The refused parameters were not reported; the accepted ones were, once.
    ground.run_until(&mut robot, 100, |g, _| {
        g.received.contains(&RobotMessage::Params(params))
    });
    let reported = |g: &Ground| {
        g.received
            .iter()
            .filter(|m| matches!(m, RobotMessage::Params(_)))
            .count()
    };
    assert_eq!(reported(&ground), 1);
    assert_eq!(ground.command(&mut robot, Command::ReportParams), DONE);
    ground.run_until(&mut robot, 100, |g, _| reported(g) == 2);
    assert_eq!(
        ground.received.last(),
        Some(&RobotMessage::Params(params)),
        "the parameters in use follow the answer"
    );
    assert_eq!(ground.command(&mut robot, Command::SetPose(pose)), DONE);
    assert_eq!(robot.pose().x, 0.0);
    assert_eq!(ground.command(&mut robot, Command::ClearMission), DONE);
    assert_eq!(robot.state(), MissionState::Empty);
    assert!(robot.mission().is_empty());
}

#[test]
fn a_repeated_command_id_takes_effect_once() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    ground.upload(&mut robot, 1, &rectangle());
    let start = GroundMessage::Command {
        id: 500,
        command: Command::Start,
    };
    ground.send(&mut robot, &start);
    ground.step(&mut robot);
    ground.send(
        &mut robot,
        &GroundMessage::Command {
            id: 501,
            command: Command::Stop,
        },
    );
    ground.send(&mut robot, &start);
    ground.step(&mut robot);
    assert_eq!(
        robot.state(),
        MissionState::Aborted,
        "the resent Start was not executed again"
    );
    let acks: Vec<_> = ground
        .received
        .iter()
        .filter(|m| matches!(m, RobotMessage::Ack { id: 500, .. }))
        .collect();
    assert_eq!(acks.len(), 2);
    // A new ground session (Hello) may reuse ids.
    ground.send(
        &mut robot,
        &GroundMessage::Hello {
            protocol_version: PROTOCOL_VERSION,
        },
    );
    ground.send(&mut robot, &start);
    ground.step(&mut robot);
    assert_eq!(robot.state(), MissionState::Running);
}

#[test]
fn uploads_are_refused_while_driving_and_the_mission_is_kept() {
    let (mut robot, mut ground) = running_rectangle();
    let status = ground.upload(&mut robot, 2, &trapezoid());
    assert_eq!(
        status,
        UploadStatus::Failed {
            mission_id: 2,
            error: UploadError::Refused(MissionRefusal::Busy)
        }
    );
    assert_eq!(robot.mission().len(), 5);
    assert_eq!(robot.state(), MissionState::Running);
}

#[test]
fn failsafe_stops_a_robot_whose_ground_went_silent_and_reports_on_return() {
    let (mut robot, mut ground) = running_rectangle();
    ground.silent = true;
    let went_silent = ground.now;
    ground.run_until(&mut robot, 5000, |_, r| r.state() == MissionState::Failsafe);
    let fired_after = ground.now - went_silent;
    assert!(
        (3000..3100).contains(&fired_after),
        "fired after {fired_after} ms"
    );
    let stopped_at = robot.pose();
    ground.run_until(&mut robot, 2000, |g, _| g.now > went_silent + 4500);
    assert_eq!(robot.pose(), stopped_at);
    ground.silent = false;
    ground.send(&mut robot, &GroundMessage::Heartbeat { time_ms: 1 });
    ground.step(&mut robot);
    let failsafes: Vec<_> = ground
        .events()
        .into_iter()
        .filter(|e| matches!(e, MissionEvent::Failsafe { .. }))
        .collect();
    assert_eq!(failsafes.len(), 1, "reported once the link is back");
    assert_eq!(robot.failsafe(), Some(failsafes[0]), "the host sees it too");
    assert!(
        matches!(failsafes[0], MissionEvent::Failsafe { mission_id: 1, stopped: true, silent_ms, .. } if silent_ms > 3000)
    );
    // Start again from the failsafe state.
    assert_eq!(ground.command(&mut robot, Command::Start), DONE);
}

#[test]
fn failsafe_can_carry_on() {
    let config = FirmwareConfig {
        failsafe_action: FailsafeAction::Continue,
        failsafe_timeout_ms: 500,
        ..FirmwareConfig::default()
    };
    let mut robot = boot(config);
    let mut ground = Ground::new();
    ground.upload(&mut robot, 1, &rectangle());
    ground.command(&mut robot, Command::Start);
    ground.silent = true;
    ground.run_until(&mut robot, 60_000, |_, r| {
        r.state() == MissionState::Completed
    });
    ground.silent = false;
    ground.send(&mut robot, &GroundMessage::Heartbeat { time_ms: 1 });
    ground.step(&mut robot);
    assert!(
        ground
            .events()
            .iter()
            .any(|e| matches!(e, MissionEvent::Failsafe { stopped: false, .. }))
    );
}

#[test]
fn robot_time_runs_faster_than_the_link_clock_when_asked() {
    let mut robot = boot(FirmwareConfig::default());
    for now in 0..100 {
        robot.advance(now, 20);
    }
    assert_eq!(robot.robot_ms(), 2000);
}

#[test]
fn a_robot_of_another_protocol_version_is_recognised() {
    let mut robot = boot(FirmwareConfig {
        protocol_version: 9,
        ..FirmwareConfig::default()
    });
    let mut decoder = FrameDecoder::<RobotMessage>::new();
    let frame = robot.poll_transmit().unwrap();
    let mut input = &frame[..];
    assert_eq!(
        decoder.decode_next(&mut input),
        Some(Err(FrameError::Version {
            received: 9,
            expected: PROTOCOL_VERSION
        }))
    );
}

/// Out and straight back: at the turn the target lies exactly behind the robot, where the
/// control law's output is zero.
fn out_and_back() -> Vec<waylink_firmware::Point> {
    [(200.0, 200.0), (400.0, 200.0), (200.0, 200.0)]
        .map(|(x, y)| waylink_firmware::Point { x, y })
        .to_vec()
}

#[test]
fn a_robot_that_makes_no_progress_stops_and_ends_the_mission_stalled() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    ground.upload(&mut robot, 9, &out_and_back());
    assert_eq!(ground.command(&mut robot, Command::Start), DONE);
    ground.run_until(&mut robot, 60_000, |_, r| {
        r.state() == MissionState::Running && r.pose().x > 370.0
    });
    let halted_at = robot.robot_ms();
    // 5 s without progress, plus a margin for the approach to the halt.
    ground.run_until(&mut robot, 7_000, |_, r| r.state() != MissionState::Running);
    assert_eq!(robot.state(), MissionState::Stalled);
    assert!(robot.robot_ms() - halted_at >= 5_000);
    let stalled = ground.events().into_iter().find_map(|e| match e {
        MissionEvent::Stalled {
            mission_id,
            target,
            distance_mm,
            stalled_ms,
            ..
        } => Some((mission_id, target, distance_mm, stalled_ms)),
        _ => None,
    });
    let (mission_id, target, distance_mm, stalled_ms) = stalled.expect("a stalled event");
    assert_eq!((mission_id, target, stalled_ms), (9, 2, 5000));
    assert!((170.0..180.0).contains(&distance_mm), "{distance_mm}");
    let stall = robot.last_stall().expect("the stall kept");
    assert_eq!((stall.target, stall.stalled_ms), (2, 5000));
    assert_eq!(stall.distance as f32, distance_mm);
    let pose = robot.pose();
    assert!((pose.x - 373.3).abs() < 1.0 && pose.y == 200.0, "{pose:?}");
    // Stopped: the pose no longer changes, and a start drives the mission again.
    let later = ground.now + 2_000;
    ground.run_until(&mut robot, 3_000, |g, _| g.now >= later);
    assert_eq!(robot.pose(), pose);
    assert_eq!(ground.command(&mut robot, Command::Start), DONE);
    assert_eq!(robot.state(), MissionState::Running);
    assert_eq!(robot.last_stall(), None, "a start forgets the stall");
}

#[test]
fn a_pose_that_is_not_finite_is_refused_naming_the_field() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    let before = robot.pose();
    let bad = [
        (f32::NAN, 0.0, 0.0, 0),
        (0.0, f32::INFINITY, 0.0, 1),
        (0.0, 0.0, f32::NEG_INFINITY, 2),
        (f32::NAN, f32::INFINITY, f32::NAN, 0),
    ];
    for (x, y, theta, field) in bad {
        let pose = waylink_protocol::Pose { x, y, theta };
        assert_eq!(
            ground.command(&mut robot, Command::SetPose(pose)),
            refused(CommandRefusal::OutOfRange(field)),
            "{pose:?}"
        );
    }
    assert_eq!(robot.pose(), before);
    ground.run_until(&mut robot, 100, |g, _| g.now % 50 == 0);
    let telemetry = ground.received.iter().rev().find_map(|m| match m {
        RobotMessage::Telemetry(t) => Some(t.pose),
        _ => None,
    });
    assert!(telemetry.is_some_and(|p| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()));
}

fn encoded(message: &GroundMessage) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    FrameEncoder::new()
        .encode(message, &mut buf)
        .unwrap()
        .to_vec()
}

#[test]
fn a_flood_of_requests_leaves_a_bounded_outbox_keeping_events_and_the_newest_telemetry() {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    ground.upload(&mut robot, 3, &rectangle());
    while robot.poll_transmit().is_some() {}
    let hello = encoded(&GroundMessage::Hello {
        protocol_version: PROTOCOL_VERSION,
    });
    let start = encoded(&GroundMessage::Command {
        id: 500,
        command: Command::Start,
    });
    robot.receive(ground.now, &start);
    for ms in 0..2000u64 {
        let now = ground.now + ms;
        for _ in 0..4 {
            robot.receive(now, &hello);
        }
        robot.advance(now, 1);
    }
    let mut decoder = FrameDecoder::<RobotMessage>::new();
    let mut queued = Vec::new();
    while let Some(frame) = robot.poll_transmit() {
        let mut input = &frame[..];
        while let Some(Ok(f)) = decoder.decode_next(&mut input) {
            queued.push(f.message);
        }
    }
    assert!(queued.len() <= 64, "{} frames queued", queued.len());
    assert!(queued.contains(&RobotMessage::Event(MissionEvent::Started {
        mission_id: 3
    })));
    let newest = queued.iter().rev().find_map(|m| match m {
        RobotMessage::Telemetry(t) => Some(t.time_ms),
        _ => None,
    });
    assert!(
        newest.is_some_and(|t| u64::from(t) + 50 >= robot.robot_ms()),
        "{newest:?}"
    );
}

#[test]
fn a_new_connection_is_answered_before_what_was_queued_for_the_previous_one() {
    let mut robot = boot(FirmwareConfig::default());
    let beat = encoded(&GroundMessage::Heartbeat { time_ms: 1 });
    for ms in 0..1000 {
        robot.receive(ms, &beat);
        robot.advance(ms, 1);
    }
    robot.on_connect();
    robot.receive(
        1000,
        &encoded(&GroundMessage::Hello {
            protocol_version: PROTOCOL_VERSION,
        }),
    );
    let mut decoder = FrameDecoder::<RobotMessage>::new();
    let ahead = std::iter::from_fn(|| robot.poll_transmit())
        .position(|frame| {
            let mut input = &frame[..];
            matches!(
                decoder.decode_next(&mut input),
                Some(Ok(Frame {
                    message: RobotMessage::Hello { .. },
                    ..
                }))
            )
        })
        .expect("a Hello answer");
    assert!(ahead <= 4, "{ahead} frames ahead of the Hello answer");
}

/// Every frame queued, decoded.
fn drain(robot: &mut Robot) -> Vec<RobotMessage> {
    let mut decoder = FrameDecoder::<RobotMessage>::new();
    let mut messages = Vec::new();
    while let Some(frame) = robot.poll_transmit() {
        let mut input = &frame[..];
        while let Some(Ok(f)) = decoder.decode_next(&mut input) {
            messages.push(f.message);
        }
    }
    messages
}

/// A robot holding a mission whose first 70 waypoints lie within d_T of the start, started
/// without anything sent since: its first control period reaches 69 waypoints at once. The
/// link time of the start.
fn flooded_with_events() -> (Box<Robot>, u64) {
    let mut robot = boot(FirmwareConfig::default());
    let mut ground = Ground::new();
    let dense: Vec<waylink_firmware::Point> = (0..70)
        .map(|i| waylink_firmware::Point {
            x: 200.0 + 0.25 * f64::from(i),
            y: 200.0,
        })
        .chain([waylink_firmware::Point { x: 600.0, y: 200.0 }])
        .collect();
    ground.upload(&mut robot, 4, &dense);
    drain(&mut robot);
    let start = encoded(&GroundMessage::Command {
        id: 900,
        command: Command::Start,
    });
    robot.receive(ground.now, &start);
    robot.advance(ground.now, 1);
    (robot, ground.now)
}

#[test]
fn a_full_outbox_keeps_its_events_and_drops_new_telemetry() {
    let (mut robot, started) = flooded_with_events();
    let dropped = robot.telemetry_dropped();
    // Telemetry is due a second later (before the failsafe); events are needed more.
    robot.advance(started + 1000, 0);
    assert_eq!(robot.telemetry_dropped(), dropped + 1);
    let queued = drain(&mut robot);
    assert_eq!(queued.len(), 64);
    assert!(queued.iter().all(|m| matches!(m, RobotMessage::Event(_))));
    assert_eq!(
        queued.last(),
        Some(&RobotMessage::Event(MissionEvent::WaypointReached {
            mission_id: 4,
            index: 69
        })),
        "the newest events are kept"
    );
}

#[test]
fn a_new_connection_to_a_full_outbox_is_greeted_first_within_the_limit() {
    let (mut robot, started) = flooded_with_events();
    robot.on_connect();
    let queued = drain(&mut robot);
    assert_eq!(queued.len(), 64);
    assert!(matches!(queued[0], RobotMessage::Hello { .. }));
    // The next message after the greeting is queued, not lost.
    robot.receive(started, &encoded(&GroundMessage::Heartbeat { time_ms: 77 }));
    assert!(matches!(
        drain(&mut robot)[..],
        [RobotMessage::Heartbeat { echo_ms: 77, .. }]
    ));
}

#[test]
fn a_configuration_that_could_not_run_is_refused_at_boot() {
    let mut config = FirmwareConfig::default();
    config.params.ticks_per_period = 0;
    let error = Robot::new(config, &mut || 1).err().unwrap();
    assert_eq!(error.name, "ticks_per_period");
    let mut config = FirmwareConfig::default();
    config.params.tick = 0.0;
    assert_eq!(Robot::new(config, &mut || 1).err().unwrap().name, "tick");
}
