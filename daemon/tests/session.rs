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
use waylink_protocol::*;
use waylink_robot::link::{EmulatedFirmware, Frames, LinkConfig, advance, boot, spawn_robot};
use waylinkd::address::Address;
use waylinkd::ids::{Hex, MissionId, RandomIds};
use waylinkd::mission::StoredMission;
use waylinkd::runs::RunOutcome;
use waylinkd::session::core::{Refusal, SessionConfig, SessionCore};
use waylinkd::session::effect::{Effect, Persist, RecordEntry};
use waylinkd::session::status::{LinkState, MissionStateView, SessionEvent};
use waylinkd::session::task::spawn_session;
use waylinkd::store::Store;

struct Bench {
    core: SessionCore,
    robot: Box<EmulatedFirmware>,
    ticks: f64,
    now: u64,
    cut: bool,
    sent: Vec<GroundMessage>,
    effects: Vec<Effect>,
}

impl Bench {
    /// A session core and a robot with boot id 1.
    fn new(config: FirmwareConfig) -> Self {
        Self::with_boot_id(config, 1)
    }

    fn with_boot_id(config: FirmwareConfig, boot_id: u32) -> Self {
        let mut core = SessionCore::new(
            "r1",
            "test",
            SessionConfig::default(),
            0,
            Box::new(RandomIds::seeded(1)),
        );
        core.on_connected(0);
        Self {
            core,
            robot: boot(config, boot_id).unwrap(),
            ticks: 0.0,
            now: 0,
            cut: false,
            sent: Vec::new(),
            effects: Vec::new(),
        }
    }

    fn step(&mut self) {
        let now = self.now;
        let out = self.core.take_output();
        let mut decoder = FrameDecoder::<GroundMessage>::new();
        let mut input = &out[..];
        while let Some(Ok(frame)) = decoder.decode_next(&mut input) {
            self.sent.push(frame.message);
        }
        if !self.cut {
            self.robot.receive(now, &out);
        }
        advance(&mut self.robot, now, 1.0, &mut self.ticks);
        let mut frames = Frames::default();
        self.robot.transmit(&mut frames);
        for frame in frames.0 {
            if !self.cut {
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
    let id = b.core.upload(b.now, &paths::rectangle()).unwrap();
    b.run_until(2000, |b| {
        b.core.status().mission.state == MissionStateView::Ready
    });
    b.core.command(b.now, Command::Start).unwrap();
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
        reason.contains("robot speaks version 3, waylinkd speaks version 2"),
        "{reason}"
    );
    b.sent.clear();
    b.run_until(10_000, |b| b.now > 8000);
    assert!(b.sent.is_empty(), "sent {:?}", b.sent);
    let points: Vec<RobotPoint> = paths::rectangle();
    assert!(matches!(
        b.core.upload(b.now, &points),
        Err(Refusal::NotConnected(_))
    ));
}

#[test]
fn a_reboot_during_a_run_interrupts_it() {
    let mut b = Bench::with_boot_id(FirmwareConfig::default(), 1);
    b.run_until(100, connected);
    b.core.upload(b.now, &paths::rectangle()).unwrap();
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
    let id = b.core.command(b.now, Command::Stop).unwrap();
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
    let stops = b
        .sent
        .iter()
        .filter(|m| {
            matches!(
                m,
                GroundMessage::Command {
                    command: Command::Stop,
                    ..
                }
            )
        })
        .count();
    assert_eq!(stops, 8);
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
    let id = b.core.upload(b.now, &paths::rectangle()).unwrap();
    b.run_until(2000, |b| {
        b.core.status().mission.state == MissionStateView::Ready
    });
    b.core.command(b.now, Command::Start).unwrap();
    b.run_until(2000, |b| b.core.status().run_id.is_some());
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
    let id = b.core.upload(b.now, &paths::rectangle()).unwrap();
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

#[test]
fn a_stop_overtakes_unanswered_commands_and_a_full_queue_refuses() {
    let mut b = Bench::new(FirmwareConfig::default());
    b.run_until(100, connected);
    b.cut = true;
    for _ in 0..4 {
        b.core
            .command(b.now, Command::SetTelemetryRate { hz: 10 })
            .unwrap();
    }
    b.run_until(1000, |b| b.now >= 500);
    b.sent.clear();
    let stop = b.core.command(b.now, Command::Stop).unwrap();
    b.step();
    assert!(
        b.sent.iter().any(|m| *m
            == GroundMessage::Command {
                id: stop,
                command: Command::Stop
            }),
        "the stop was not sent at once: {:?}",
        b.sent
    );
    for _ in 0..3 {
        b.core.command(b.now, Command::Pause).unwrap();
    }
    let refused = b.core.command(b.now, Command::Pause).unwrap_err();
    assert!(matches!(refused, Refusal::Busy(_)), "{refused:?}");
    assert!(refused.to_string().contains("8 commands"), "{refused}");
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
    b.core.upload(b.now, &paths::rectangle()).unwrap();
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
