//! Session tests: the sans-IO core against the real firmware, millisecond by millisecond
//! (heartbeats, liveness, version mismatch, reboots, command timeouts), and the async shell
//! under tokio's paused clock (backoff) and over real TCP (a link killed and restored).

mod common;

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::watch;
use waylink_firmware::FirmwareConfig;
use waylink_firmware::Point as RobotPoint;
use waylink_host::paths;
use waylink_protocol::sim::{LinkModel, SimLink};
use waylink_protocol::*;
use waylink_robot::link::{EmulatedFirmware, Frames, LinkConfig, advance, boot, spawn_robot};
use waylinkd::address::Address;
use waylinkd::ids::{Hex, MissionId, RandomIds};
use waylinkd::mission::StoredMission;
use waylinkd::runs::RunOutcome;
use waylinkd::session::core::{Refusal, SessionConfig, SessionCore};
use waylinkd::session::effect::{Effect, Persist, RecordEntry};
use waylinkd::session::sequence::REORDER_HORIZON_MS;
use waylinkd::session::status::{LinkState, MissionStateView, SessionEvent};
use waylinkd::session::task::spawn_session;
use waylinkd::store::Store;

struct Bench {
    core: SessionCore,
    robot: Box<EmulatedFirmware>,
    ticks: f64,
    now: u64,
    cut: bool,
    /// Drops the robot's acks (a robot that sends telemetry but answers no command).
    drop_acks: bool,
    sent: Vec<GroundMessage>,
    effects: Vec<Effect>,
    /// Simulated links, ground to robot and robot to ground (else bytes pass at once).
    links: Option<(SimLink, SimLink)>,
}

impl Bench {
    /// A session core and a robot with boot id 1.
    fn new(config: FirmwareConfig) -> Self {
        Self::with_boot_id(config, 1)
    }

    fn with_boot_id(config: FirmwareConfig, boot_id: u32) -> Self {
        Self::with_session(config, boot_id, SessionConfig::default())
    }

    fn with_session(config: FirmwareConfig, boot_id: u32, session: SessionConfig) -> Self {
        let mut core = SessionCore::new("r1", "test", session, 0, Box::new(RandomIds::seeded(1)));
        core.on_connected(0);
        Self {
            core,
            robot: boot(config, boot_id).unwrap(),
            ticks: 0.0,
            now: 0,
            cut: false,
            drop_acks: false,
            sent: Vec::new(),
            effects: Vec::new(),
            links: None,
        }
    }

    /// A bench whose frames cross seeded simulated links shaped as `model` both ways.
    fn over(model: LinkModel, seed: u64) -> Self {
        let mut b = Self::new(FirmwareConfig::default());
        b.links = Some((
            SimLink::new(model.clone(), seed.wrapping_mul(2)),
            SimLink::new(model, seed.wrapping_mul(2) + 1),
        ));
        b
    }

    fn step(&mut self) {
        let now = self.now;
        let out = self.core.take_output();
        let mut decoder = FrameDecoder::<GroundMessage>::new();
        let mut input = &out[..];
        while let Some(Ok(frame)) = decoder.decode_next(&mut input) {
            self.sent.push(frame.message);
        }
        let mut frames = Frames::default();
        let mut uplinked = Vec::new();
        match self.links.as_mut() {
            Some((up, down)) => {
                for frame in out.split_inclusive(|&b| b == 0) {
                    up.send(now, frame);
                }
                while let Some(frame) = up.receive(now) {
                    uplinked.push(frame);
                }
                while let Some(frame) = down.receive(now) {
                    frames.0.push(frame);
                }
            }
            None => uplinked.push(out),
        }
        if !self.cut {
            for bytes in uplinked {
                self.robot.receive(now, &bytes);
            }
        }
        advance(&mut self.robot, now, 1.0, &mut self.ticks);
        match self.links.as_mut() {
            Some((_, down)) => {
                let mut sent = Frames::default();
                self.robot.transmit(&mut sent);
                for frame in sent.0 {
                    down.send(now, &frame);
                }
            }
            None => self.robot.transmit(&mut frames),
        }
        for frame in frames.0 {
            let ack = matches!(
                FrameDecoder::<RobotMessage>::new().decode_next(&mut &frame[..]),
                Some(Ok(Frame {
                    message: RobotMessage::Ack { .. },
                    ..
                }))
            );
            let dropped = self.cut || (self.drop_acks && ack);
            if !dropped {
                self.core.on_bytes(now, &frame);
            }
        }
        self.core.poll(now);
        self.effects.extend(self.core.take_effects());
        self.now += 1;
    }

    fn run_until(&mut self, limit_ms: u64, mut done: impl FnMut(&mut Self) -> bool) {
        let deadline = self.now + limit_ms;
        while !done(self) {
            assert!(
                self.now < deadline,
                "condition not met within {limit_ms} ms: {:#?}",
                self.core.status()
            );
            self.step();
        }
    }

    fn events(&mut self) -> Vec<Arc<SessionEvent>> {
        self.core.take_events()
    }
}

/// Uploads the rectangle, starts it and runs it to completion; the mission id.
fn complete_rectangle(b: &mut Bench) -> MissionId {
    let id = drive_rectangle(b);
    b.run_until(60_000, |b| {
        b.core.status().mission.state == MissionStateView::Completed
    });
    id
}

fn connected(b: &mut Bench) -> bool {
    b.core.status().link == LinkState::Connected
}

#[test]
fn handshake_then_a_heartbeat_every_second() {
    let mut b = Bench::with_boot_id(FirmwareConfig::default(), 0xabc);
    b.run_until(100, connected);
    let status = b.core.status();
    assert_eq!(status.robot.unwrap().boot_id, Hex(0xabc));
    assert!(matches!(
        b.sent[0],
        GroundMessage::Hello {
            protocol_version: PROTOCOL_VERSION
        }
    ));
    b.sent.clear();
    let start = b.now;
    b.run_until(20_000, |b| b.now >= start + 10_000);
    let beats: Vec<u32> = b
        .sent
        .iter()
        .filter_map(|m| {
            if let GroundMessage::Heartbeat { time_ms } = m {
                Some(*time_ms)
            } else {
                None
            }
        })
        .collect();
    // One per second, on the second (the one due at 10 000 ms is still in the output buffer).
    let expected: Vec<u32> = (1..=9).map(|s| s * 1000).collect();
    assert_eq!(beats, expected, "window starting at {start} ms");
    assert!(b.core.status().stats.rtt_ms.is_some());
}

#[test]
fn silence_marks_the_link_lost_after_the_timeout_and_any_frame_restores_it() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    b.cut = true;
    let cut_at = b.now;
    b.run_until(5000, |b| b.core.status().link == LinkState::Lost);
    let after = b.now - cut_at;
    assert!((3000..3100).contains(&after), "lost after {after} ms");
    let status = b.core.status();
    assert!(
        status
            .reason
            .unwrap()
            .contains("no frame from the robot for 3.0 s")
    );
    assert_eq!(status.stats.link_losses, 1);
    b.cut = false;
    b.run_until(100, connected);
}

#[test]
fn a_robot_of_another_protocol_version_is_reported_and_sent_nothing() {
    let mut b = Bench::new(FirmwareConfig {
        protocol_version: PROTOCOL_VERSION + 1,
        ..FirmwareConfig::default()
    });
    b.run_until(1000, |b| b.core.status().link == LinkState::Error);
    let reason = b.core.status().reason.unwrap();
    assert!(
        reason.contains("robot speaks version 4, waylinkd speaks version 3"),
        "{reason}"
    );
    b.sent.clear();
    b.run_until(10_000, |b| b.now > 8000);
    assert!(b.sent.is_empty(), "sent {:?}", b.sent);
    let points: Vec<RobotPoint> = paths::rectangle();
    assert!(matches!(
        b.core.upload(b.now, &points, false),
        Err(Refusal::NotConnected(_))
    ));
}

#[test]
fn a_reboot_during_a_run_interrupts_it() {
    let mut b = Bench::with_boot_id(FirmwareConfig::default(), 1);
    b.run_until(100, connected);
    b.core.upload(b.now, &paths::rectangle(), false).unwrap();
    b.run_until(2000, |b| {
        b.core.status().mission.state == MissionStateView::Ready
    });
    b.core.command(b.now, Command::Start).unwrap();
    b.run_until(2000, |b| b.core.status().run_id.is_some());
    let started = b.now;
    b.run_until(5000, |b| b.now >= started + 3000);
    b.robot = boot(FirmwareConfig::default(), 2).unwrap();
    b.run_until(2000, |b| {
        b.core.status().robot.is_some_and(|r| r.boot_id == Hex(2))
    });
    let status = b.core.status();
    assert_eq!(status.mission.state, MissionStateView::Interrupted);
    assert!(
        status
            .mission
            .reason
            .unwrap()
            .contains("rebooted (boot id 00000001 → 00000002)")
    );
    let events = b.events();
    assert!(
        events
            .iter()
            .any(|e| matches!(&**e, SessionEvent::Robot { rebooted: true, .. }))
    );
    let report = events
        .iter()
        .find_map(|e| {
            if let SessionEvent::Run { report } = &**e {
                Some(report.clone())
            } else {
                None
            }
        })
        .unwrap();
    assert_eq!(report.outcome, RunOutcome::Interrupted);
    assert!(report.metrics.samples > 50);
}

#[test]
fn an_unanswered_command_times_out_after_its_retries() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    b.cut = true;
    let rate = Command::SetTelemetryRate { hz: 10 };
    let id = b.core.command(b.now, rate).unwrap();
    let mut outcome = None;
    b.run_until(20_000, |b| {
        outcome = b
            .core
            .take_outcomes()
            .into_iter()
            .find(|(i, _, _)| *i == id)
            .map(|(_, _, o)| o);
        outcome.is_some()
    });
    assert_eq!(outcome, Some(CommandOutcome::TimedOut { attempts: 8 }));
    let sent = b
        .sent
        .iter()
        .filter(|m| matches!(m, GroundMessage::Command { command, .. } if *command == rate))
        .count();
    assert_eq!(sent, 8);
}

#[tokio::test(start_paused = true)]
async fn a_failing_link_is_retried_with_capped_backoff() {
    let dir = common::TempDir::new("backoff");
    let store = Store::open(&dir.0, None).unwrap();
    let (_stop, stop_rx) = watch::channel(false);
    let address = Address::parse("serial:/dev/waylink-does-not-exist").unwrap();
    let (session, _task) =
        spawn_session("r1", &address, SessionConfig::default(), store, stop_rx).unwrap();
    let mut status = session.status_watch();
    let mut delays = Vec::new();
    let start = tokio::time::Instant::now();
    while delays.len() < 8 {
        status.changed().await.unwrap();
        let s = status.borrow_and_update().clone();
        if let Some(reason) = s.reason.filter(|_| s.link == LinkState::Error) {
            assert!(
                reason.contains("cannot open serial:/dev/waylink-does-not-exist"),
                "{reason}"
            );
            let delay = reason
                .rsplit("retrying in ")
                .next()
                .unwrap()
                .trim_end_matches(" s")
                .to_string();
            if delays.last() != Some(&delay) || delays.len() >= 6 {
                delays.push(delay);
            }
        }
    }
    assert_eq!(
        delays,
        [
            "0.25", "0.50", "1.00", "2.00", "4.00", "5.00", "5.00", "5.00"
        ]
    );
    let elapsed = start.elapsed();
    assert!(
        elapsed >= Duration::from_millis(250 + 500 + 1000 + 2000 + 4000 + 5000),
        "{elapsed:?}"
    );
}

#[tokio::test]
async fn a_killed_link_is_noticed_and_the_session_recovers_when_it_returns() {
    let dir = common::TempDir::new("recover");
    let store = Store::open(&dir.0, None).unwrap();
    let serve = |port: u16, boot_id: u32| async move {
        let listener = tokio::net::TcpListener::bind(("127.0.0.1", port))
            .await
            .unwrap();
        let port = listener.local_addr().unwrap().port();
        let (stop, stop_rx) = watch::channel(false);
        let (robot, _) = spawn_robot(
            boot(FirmwareConfig::default(), boot_id).unwrap(),
            LinkConfig::default(),
            stop_rx,
        );
        let accept = tokio::spawn(waylink_robot::transport::serve_tcp(listener, robot));
        (port, stop, accept)
    };
    let (port, stop, accept) = serve(0, 10).await;
    let (_session_stop, stop_rx) = watch::channel(false);
    let address = Address::parse(&format!("tcp:127.0.0.1:{port}")).unwrap();
    let (session, _task) =
        spawn_session("r1", &address, SessionConfig::default(), store, stop_rx).unwrap();
    let mut status = session.status_watch();
    let wait = |what: &'static str, pred: fn(&waylinkd::session::status::RobotStatus) -> bool| {
        let mut status = status.clone();
        async move {
            tokio::time::timeout(Duration::from_secs(15), status.wait_for(pred))
                .await
                .unwrap_or_else(|_| panic!("not {what}"))
                .unwrap()
                .clone()
        }
    };
    let first = wait("connected", |s| s.link == LinkState::Connected).await;
    assert_eq!(first.robot.unwrap().boot_id, Hex(10));
    // Kill the robot: its host stops and the listener goes away.
    stop.send_replace(true);
    accept.abort();
    let down = wait("down", |s| s.link == LinkState::Error).await;
    assert!(down.reason.unwrap().contains("retrying"));
    // The robot comes back on the same port, freshly booted.
    let (_, _stop2, _accept2) = serve(port, 11).await;
    let back = wait("reconnected", |s| {
        s.link == LinkState::Connected && s.robot.is_some_and(|r| r.boot_id == Hex(11))
    })
    .await;
    assert!(back.stats.connects >= 2);
    status.borrow_and_update();
}

#[test]
fn an_upload_and_a_run_are_decided_as_effects_in_order() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    let id = complete_rectangle(&mut b);
    let writes: Vec<&Persist> = b
        .effects
        .iter()
        .filter_map(|e| match e {
            Effect::Persist(write) => Some(write),
            Effect::LoadMission(_) => None,
        })
        .collect();
    let position = |f: &dyn Fn(&Persist) -> bool| writes.iter().position(|w| f(w)).unwrap();
    let mission =
        position(&|w| matches!(w, Persist::Mission { mission, .. } if mission.mission_id == id));
    let uploaded =
        position(&|w| matches!(w, Persist::Upload { record, .. } if record.mission_id == id));
    let opened = position(
        &|w| matches!(w, Persist::OpenRecording { mission, .. } if mission.mission_id == id),
    );
    let finished = position(&|w| matches!(w, Persist::FinishRun { .. }));
    assert!(mission < uploaded && uploaded < opened && opened < finished);
    let Persist::FinishRun { report, .. } = writes[finished] else {
        unreachable!()
    };
    assert_eq!(
        (report.outcome, report.mission_id),
        (RunOutcome::Completed, id)
    );
    let poses = writes[opened..finished]
        .iter()
        .filter(|w| {
            matches!(
                w,
                Persist::Record {
                    entry: RecordEntry::Pose(_),
                    ..
                }
            )
        })
        .count();
    assert_eq!(poses as u64, report.metrics.samples);
    assert!(
        writes[finished..]
            .iter()
            .all(|w| !matches!(w, Persist::Record { .. })),
        "nothing is recorded after the run ended"
    );
}

#[test]
fn ids_come_from_the_injected_source() {
    let ids = || {
        let mut b = Bench::new(FirmwareConfig::default());
        b.run_until(100, connected);
        let mission = complete_rectangle(&mut b);
        let run = b.effects.iter().find_map(|e| match e {
            Effect::Persist(Persist::FinishRun { report, .. }) => Some(report.id.clone()),
            _ => None,
        });
        (mission, run.unwrap())
    };
    let (first, second) = (ids(), ids());
    assert_eq!(first.0, second.0, "the same seed gives the same mission id");
    assert_eq!(
        first.1.as_str()[13..],
        second.1.as_str()[13..],
        "and the same run tag"
    );
}

#[test]
fn a_mission_the_robot_holds_is_looked_up_and_its_run_scored() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    let id = drive_rectangle(&mut b);
    let mission = b.core.mission().unwrap();
    // A new session (a restarted daemon) meets the robot mid-run.
    for found in [None, Some((*mission).clone())] {
        b.core = SessionCore::new(
            "r1",
            "test",
            SessionConfig::default(),
            0,
            Box::new(RandomIds::seeded(2)),
        );
        b.core.on_connected(b.now);
        b.effects.clear();
        b.run_until(2000, connected);
        let asked: Vec<_> = b
            .effects
            .iter()
            .filter_map(|e| match e {
                Effect::LoadMission(asked) => Some(*asked),
                Effect::Persist(_) => None,
            })
            .collect();
        assert_eq!(asked, [id], "asked once for the held mission");
        b.run_until(500, |b| b.core.status().pose.is_some());
        assert!(b.core.status().run_id.is_none(), "no run before the answer");
        let known = found.is_some();
        b.core.on_mission_loaded(b.now, id, found);
        b.step();
        assert_eq!(b.core.status().run_id.is_some(), known);
        assert_eq!(b.core.mission().is_some(), known);
    }
}

#[test]
fn a_failed_look_up_is_asked_again() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    let id = b.core.upload(b.now, &paths::rectangle(), false).unwrap();
    b.run_until(2000, |b| {
        b.core.status().mission.state == MissionStateView::Ready
    });
    let mission = b.core.mission().unwrap();
    b.core = SessionCore::new(
        "r1",
        "test",
        SessionConfig::default(),
        0,
        Box::new(RandomIds::seeded(3)),
    );
    b.core.on_connected(b.now);
    b.effects.clear();
    let asked = |b: &mut Bench| {
        let n = b
            .effects
            .iter()
            .filter(|e| matches!(e, Effect::LoadMission(m) if *m == id))
            .count();
        b.effects.clear();
        n
    };
    b.run_until(2000, connected);
    assert_eq!(asked(&mut b), 1);
    b.core.on_mission_lookup_failed(b.now, id);
    // The robot reports its mission with every heartbeat answer: asked again then.
    b.run_until(3000, |b| {
        b.effects
            .iter()
            .any(|e| matches!(e, Effect::LoadMission(_)))
    });
    assert_eq!(asked(&mut b), 1);
    b.core
        .on_mission_loaded(b.now, id, Some((*mission).clone()));
    assert!(b.core.mission().is_some());
}

#[test]
fn a_robot_that_starts_another_mission_mid_run_ends_the_first_run() {
    let mut core = SessionCore::new(
        "r1",
        "test",
        SessionConfig::default(),
        0,
        Box::new(RandomIds::seeded(4)),
    );
    let a = StoredMission::new(MissionId::new(1), &paths::rectangle());
    let b = StoredMission::new(MissionId::new(2), &paths::trapezoid());
    core.add_mission(a);
    core.add_mission(b);
    core.on_connected(0);
    let mut encoder = FrameEncoder::new();
    let mut feed = |core: &mut SessionCore, now: u64, message: RobotMessage| {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let frame = encoder.encode(&message, &mut buf).unwrap().to_vec();
        core.on_bytes(now, &frame);
    };
    let summary = MissionSummary {
        mission_id: 1,
        count: 5,
        crc: 0,
        state: MissionState::Ready,
    };
    let hello = RobotMessage::Hello {
        protocol_version: PROTOCOL_VERSION,
        boot_id: 1,
        waypoint_capacity: 1024,
        mission: summary,
        params: waylink_firmware::params::RobotParams::default().controller(),
        failsafe: FailsafeSetting {
            timeout_ms: 3000,
            action: FailsafeAction::Stop,
        },
    };
    feed(&mut core, 1, hello);
    for (now, mission_id) in [(2, 1), (3, 2)] {
        feed(
            &mut core,
            now,
            RobotMessage::Event(MissionEvent::Started { mission_id }),
        );
    }
    let finished: Vec<_> = core
        .take_effects()
        .into_iter()
        .filter_map(|e| match e {
            Effect::Persist(Persist::FinishRun { report, .. }) => Some(report),
            _ => None,
        })
        .collect();
    assert_eq!(finished.len(), 1);
    assert_eq!(
        (finished[0].mission_id, finished[0].outcome),
        (MissionId::new(1), RunOutcome::Interrupted)
    );
    assert!(
        finished[0]
            .reason
            .as_deref()
            .unwrap()
            .contains("started mission 00000002")
    );
    assert!(
        core.status().run_id.is_some(),
        "the new mission's run goes on"
    );
}

fn is_stop(message: &GroundMessage) -> bool {
    matches!(
        message,
        GroundMessage::Command {
            command: Command::Stop,
            ..
        }
    )
}

/// The outcome of command `id`, once it has one.
fn outcome_of(b: &mut Bench, id: u16) -> Option<CommandOutcome> {
    b.core
        .take_outcomes()
        .into_iter()
        .find(|(i, _, _)| *i == id)
        .map(|(_, _, o)| o)
}

/// Uploads the rectangle and starts it; returns once the robot drives it, with the mission id.
fn drive_rectangle(b: &mut Bench) -> MissionId {
    let id = b.core.upload(b.now, &paths::rectangle(), false).unwrap();
    b.run_until(2000, |b| {
        b.core.status().mission.state == MissionStateView::Ready
    });
    b.core.command(b.now, Command::Start).unwrap();
    b.run_until(2000, |b| b.robot.state() == MissionState::Running);
    b.run_until(500, |b| b.core.status().run_id.is_some());
    id
}

#[test]
fn a_stop_behind_eight_unanswered_commands_goes_out_at_once_alone_and_cancels_them() {
    // Issue 28: a robot that sends telemetry but answers nothing, 8 commands waiting.
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    drive_rectangle(&mut b);
    b.drop_acks = true;
    let rate = Command::SetTelemetryRate { hz: 50 };
    let waiting: Vec<u16> = (0..COMMAND_QUEUE_CAPACITY)
        .map(|_| b.core.command(b.now, rate).unwrap())
        .collect();
    b.run_until(1000, |b| b.now >= 300);
    let refused = b.core.command(b.now, rate).unwrap_err();
    assert!(matches!(refused, Refusal::Busy(_)), "{refused:?}");
    b.core.take_outcomes();
    b.sent.clear();
    let asked_at = b.now;
    let stop = b.core.command(b.now, Command::Stop).unwrap();
    let cancelled: Vec<_> = b.core.take_outcomes();
    assert_eq!(
        cancelled,
        waiting
            .iter()
            .map(|&id| (id, rate, CommandOutcome::Cancelled { by: stop }))
            .collect::<Vec<_>>()
    );
    b.step();
    assert_eq!(
        b.sent,
        [GroundMessage::Command {
            id: stop,
            command: Command::Stop
        }],
        "the stop was not sent at once"
    );
    assert_eq!(b.core.status().stop.map(|s| s.id), Some(stop));
    b.run_until(100, |b| b.robot.state() == MissionState::Aborted);
    // No answer comes: the stop is resent, alone, until the robot's failsafe has certainly
    // acted (3 s after the last other frame, plus the margin).
    let mut outcome = None;
    b.run_until(10_000, |b| {
        outcome = outcome_of(b, stop);
        outcome.is_some()
    });
    assert!(
        matches!(outcome, Some(CommandOutcome::TimedOut { attempts }) if attempts > 3),
        "{outcome:?}"
    );
    let given_up = b.now - asked_at;
    assert!(
        (3000..=4000 + 10).contains(&given_up),
        "gave up after {given_up} ms"
    );
    assert!(b.sent.iter().all(is_stop), "{:?}", b.sent);
    assert_eq!(b.core.status().stop, None);
    // Then the session speaks again.
    b.sent.clear();
    b.run_until(1500, |b| {
        b.sent
            .iter()
            .any(|m| matches!(m, GroundMessage::Heartbeat { .. }))
    });
}

#[test]
fn a_stop_while_the_link_is_down_says_so_and_is_delivered_when_it_is_back() {
    let firmware = FirmwareConfig {
        failsafe_timeout_ms: 20_000,
        ..FirmwareConfig::default()
    };
    // The session assumes 3 s until the robot's hello says 20 s.
    let mut b = Bench::with_session(firmware, 1, SessionConfig::default());
    b.run_until(100, connected);
    drive_rectangle(&mut b);
    b.cut = true;
    b.run_until(5000, |b| b.core.status().link == LinkState::Lost);
    let refusal = b.core.command(b.now, Command::Stop).unwrap_err();
    let Refusal::Unreachable { failsafe_in_ms, .. } = &refusal else {
        panic!("{refusal:?}")
    };
    // Heartbeats went out until the stop was asked for: the robot may have heard them.
    assert!(
        failsafe_in_ms.is_some_and(|ms| (20_000..=21_000).contains(&ms)),
        "{failsafe_in_ms:?}"
    );
    assert!(
        refusal.to_string().contains("cannot be reached"),
        "{refusal}"
    );
    let stop = b
        .core
        .status()
        .stop
        .expect("the stop shows while it is retried");
    let until = b.now + 5000;
    b.run_until(5000, |b| b.now >= until);
    assert_eq!(b.robot.state(), MissionState::Running);
    assert!(b.core.status().stop.is_some());
    link_back_and_stopped(&mut b, stop.id);
}

/// Brings the cut link back and waits for the pending stop `id` to be answered: it goes out
/// first, and the robot aborts its mission.
fn link_back_and_stopped(b: &mut Bench, id: u16) {
    b.sent.clear();
    b.cut = false;
    let mut outcome = None;
    b.run_until(3000, |b| {
        outcome = outcome_of(b, id);
        outcome.is_some()
    });
    assert_eq!(outcome, Some(CommandOutcome::Answered(AckResult::Done)));
    assert_eq!(b.robot.state(), MissionState::Aborted);
    assert!(is_stop(&b.sent[0]), "{:?}", b.sent);
    assert_eq!(b.core.status().stop, None);
}

#[test]
fn a_stop_that_never_reaches_the_robot_ends_once_its_failsafe_has_certainly_fired() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    drive_rectangle(&mut b);
    b.cut = true;
    b.run_until(5000, |b| b.core.status().link == LinkState::Lost);
    let refusal = b.core.command(b.now, Command::Stop).unwrap_err();
    assert!(
        matches!(refusal, Refusal::Unreachable { .. }),
        "{refusal:?}"
    );
    let stop = b.core.status().stop.unwrap();
    let mut outcome = None;
    b.run_until(10_000, |b| {
        outcome = outcome_of(b, stop.id);
        outcome.is_some()
    });
    assert!(
        matches!(outcome, Some(CommandOutcome::TimedOut { .. })),
        "{outcome:?}"
    );
    assert_eq!(
        b.robot.state(),
        MissionState::Failsafe,
        "given up before the failsafe fired"
    );
    assert_eq!(b.core.status().stop, None);
}

#[test]
fn a_stop_for_a_robot_whose_failsafe_carries_on_is_never_given_up() {
    let mut b = Bench::new(FirmwareConfig {
        failsafe_action: waylink_protocol::FailsafeAction::Continue,
        ..FirmwareConfig::default()
    });
    b.run_until(100, connected);
    drive_rectangle(&mut b);
    b.cut = true;
    b.run_until(5000, |b| b.core.status().link == LinkState::Lost);
    let refusal = b.core.command(b.now, Command::Stop).unwrap_err();
    let Refusal::Unreachable { failsafe_in_ms, .. } = &refusal else {
        panic!("{refusal:?}")
    };
    assert_eq!(*failsafe_in_ms, None);
    assert!(refusal.to_string().contains("carry on"), "{refusal}");
    let stop = b.core.status().stop.unwrap();
    assert_eq!(stop.failsafe_by_unix_ms, None);
    // Well past the failsafe timeout (3 s) and its margin the robot still drives, and the
    // stop is still pending.
    let until = b.now + 10_000;
    b.run_until(15_000, |b| b.now >= until);
    assert_eq!(b.robot.state(), MissionState::Running);
    assert_eq!(outcome_of(&mut b, stop.id), None);
    assert!(b.core.status().stop.is_some());
    // The link comes back: the stop goes out first and is answered.
    link_back_and_stopped(&mut b, stop.id);
}

#[test]
fn start_is_refused_when_the_robot_is_far_from_the_first_waypoint() {
    let mut b = Bench::new(FirmwareConfig {
        start_pose: waylink_firmware::Pose {
            x: 1460.0,
            y: 200.0,
            theta: 0.0,
        },
        ..FirmwareConfig::default()
    });
    b.run_until(100, connected);
    b.core.upload(b.now, &paths::rectangle(), false).unwrap();
    b.run_until(2000, |b| {
        b.core.status().mission.state == MissionStateView::Ready
    });
    let refused = b.core.command(b.now, Command::Start).unwrap_err();
    assert_eq!(
        refused,
        Refusal::TooFar {
            distance_mm: 1260.0,
            limit_mm: 27.0
        }
    );
    assert!(refused.to_string().contains("1260 mm"), "{refused}");
    assert_eq!(b.robot.state(), MissionState::Ready);
}

/// The runs the session finished so far: their outcomes.
fn finished_runs(b: &Bench) -> Vec<RunOutcome> {
    b.effects
        .iter()
        .filter_map(|e| match e {
            Effect::Persist(Persist::FinishRun { report, .. }) => Some(report.outcome),
            _ => None,
        })
        .collect()
}

#[test]
fn reordered_frames_make_exactly_one_run_per_start_over_many_seeds() {
    // The `lossy` robot's latency and jitter (waylink.example.toml): frames overtake each
    // other both ways. A short triangle that ends where it began, started three times.
    let model = LinkModel {
        latency_ms: 20,
        jitter_ms: 10,
        ..LinkModel::default()
    };
    let triangle: Vec<RobotPoint> = [
        (200.0, 200.0),
        (320.0, 200.0),
        (260.0, 300.0),
        (200.0, 200.0),
    ]
    .map(|(x, y)| RobotPoint { x, y })
    .to_vec();
    let starts = 3;
    for seed in 0..24 {
        let mut b = Bench::over(model.clone(), seed);
        b.run_until(1000, connected);
        b.core.upload(b.now, &triangle, false).unwrap();
        b.run_until(3000, |b| {
            b.core.status().mission.state == MissionStateView::Ready
        });
        for start in 1..=starts {
            b.run_until(3000, |b| b.core.command(b.now, Command::Start).is_ok());
            b.run_until(1000, |b| b.robot.state() == MissionState::Running);
            b.run_until(30_000, |b| b.robot.state() == MissionState::Completed);
            // Long enough for every late frame to land.
            let settle = b.now + 300;
            b.run_until(1000, |b| b.now >= settle);
            assert_eq!(
                finished_runs(&b),
                vec![RunOutcome::Completed; start],
                "seed {seed}, start {start}: phantom or missing runs"
            );
            assert_eq!(b.core.status().mission.state, MissionStateView::Completed);
        }
    }
}

#[test]
fn a_robot_still_driving_the_mission_of_a_run_ended_at_shutdown_is_stopped_not_taken_up() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    let id = drive_rectangle(&mut b);
    let run = b.core.status().run_id.unwrap().to_string();
    // The daemon shuts down and its stop never reaches the robot.
    b.cut = true;
    assert!(
        b.core.shut_down(b.now).unwrap().is_some(),
        "a stop was sent"
    );
    let ended = b.core.take_effects().into_iter().find_map(|e| match e {
        Effect::Persist(Persist::FinishRun { report, .. }) => Some(report),
        _ => None,
    });
    let ended = ended.expect("the run ended");
    assert_eq!(
        (ended.outcome, ended.reason.as_deref()),
        (
            RunOutcome::Interrupted,
            Some("the ground station shut down")
        )
    );
    b.step();
    assert_eq!(
        b.robot.state(),
        MissionState::Running,
        "the robot drives on"
    );
    // The restarted daemon, told by its store how that run ended, meets the robot mid-run.
    b.cut = false;
    b.core = SessionCore::new(
        "r1",
        "test",
        SessionConfig::default(),
        0,
        Box::new(RandomIds::seeded(2)),
    );
    b.core.left_at_shutdown(run.clone(), id);
    b.core.on_connected(b.now);
    b.effects.clear();
    b.run_until(2000, |b| b.robot.state() == MissionState::Aborted);
    b.step();
    let status = b.core.status();
    assert!(status.run_id.is_none(), "no new run: {status:#?}");
    assert!(
        !b.effects
            .iter()
            .any(|e| matches!(e, Effect::Persist(Persist::OpenRecording { .. }))),
        "no recording opened"
    );
    let reason = status.mission.reason.unwrap_or_default();
    assert!(
        reason.contains(&format!(
            "whose run {run} ended when the ground station shut down"
        )),
        "{reason}"
    );
}

#[test]
fn a_pose_that_is_not_finite_keeps_the_last_finite_one() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    b.run_until(1000, |b| b.core.status().pose.is_some());
    let last = b.core.status().pose.unwrap();
    // The hand-made frames are numbered from 0: past the reordering horizon after the robot's
    // last frame, they are taken as the newest whatever their number.
    b.cut = true;
    let resume = b.now + REORDER_HORIZON_MS + 1;
    b.run_until(1000, |b| b.now >= resume);
    let mut encoder = FrameEncoder::new();
    for (i, bad) in [f32::NAN, f32::INFINITY].into_iter().enumerate() {
        let telemetry = Telemetry {
            time_ms: last.t_ms + 1 + i as u32,
            pose: Pose {
                x: bad,
                y: 0.0,
                theta: bad,
            },
            v_cmd: 0.0,
            omega_cmd: 0.0,
            v_meas: 0.0,
            omega_meas: 0.0,
            target_index: 0,
            mission_id: 0,
            state: MissionState::Empty,
            steps_right: 0,
            steps_left: 0,
        };
        let mut buf = [0u8; MAX_FRAME_LEN];
        let frame = encoder
            .encode(&RobotMessage::Telemetry(telemetry), &mut buf)
            .unwrap();
        b.core.on_bytes(b.now, frame);
        let pose = b.core.status().pose.unwrap();
        assert_eq!(pose.t_ms, telemetry.time_ms, "the frame was taken");
        assert_eq!((pose.x, pose.y, pose.theta), (last.x, last.y, last.theta));
    }
}

/// The poses recorded so far.
fn recorded_poses(b: &Bench) -> usize {
    b.effects
        .iter()
        .filter(|e| {
            matches!(
                e,
                Effect::Persist(Persist::Record {
                    entry: RecordEntry::Pose(_),
                    ..
                })
            )
        })
        .count()
}

/// A telemetry frame no later than the run's last sample (a robot that repeats one, or frames
/// overtaking each other) is neither scored nor recorded: the recording holds one pose per
/// scored sample, as a replay of it scores the run again.
#[test]
fn a_repeated_sample_is_neither_scored_nor_recorded() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    let id = drive_rectangle(&mut b);
    b.run_until(1000, |b| recorded_poses(b) >= 3);
    let last = b.core.status().pose.unwrap();
    // Past the reordering horizon a hand-made frame (numbered from 0) is taken as the newest.
    b.cut = true;
    let resume = b.now + REORDER_HORIZON_MS + 1;
    b.run_until(1000, |b| b.now >= resume);
    let before = recorded_poses(&b);
    let telemetry = Telemetry {
        time_ms: last.t_ms,
        pose: Pose {
            x: last.x as f32,
            y: last.y as f32,
            theta: last.theta as f32,
        },
        v_cmd: 0.0,
        omega_cmd: 0.0,
        v_meas: 0.0,
        omega_meas: 0.0,
        target_index: 1,
        mission_id: id.get(),
        state: MissionState::Running,
        steps_right: 0,
        steps_left: 0,
    };
    let mut buf = [0u8; MAX_FRAME_LEN];
    let frame = FrameEncoder::new()
        .encode(&RobotMessage::Telemetry(telemetry), &mut buf)
        .unwrap();
    b.core.on_bytes(b.now, frame);
    b.core.poll(b.now);
    b.effects.extend(b.core.take_effects());
    assert_eq!(
        recorded_poses(&b),
        before,
        "the repeated sample was recorded"
    );
    b.cut = false;
    b.run_until(60_000, |b| !finished_runs(b).is_empty());
    let samples = b
        .effects
        .iter()
        .find_map(|e| match e {
            Effect::Persist(Persist::FinishRun { report, .. }) => Some(report.metrics.samples),
            _ => None,
        })
        .unwrap();
    assert_eq!(
        recorded_poses(&b) as u64,
        samples,
        "one pose per scored sample"
    );
}
