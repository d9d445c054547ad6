//! The store's writer stalled: a robot's writes wait behind a locked database, and no other
//! robot's heartbeats or HTTP answers wait with them. Store failures answer with an error,
//! never with missing data.

mod common;

use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::*;
use serde_json::json;
use waylinkd::session::status::{LinkState, MissionStateView};

/// How long the test holds the database locked.
const STALL: Duration = Duration::from_secs(2);
/// The most any heartbeat or HTTP answer of another robot may be delayed by it.
const SLACK: Duration = Duration::from_millis(50);

/// Times when robot `name`'s session sent a frame, from its status, until `until`.
async fn sends(d: &TestDaemon, name: &str, until: Instant) -> Vec<Instant> {
    let mut status = d.session(name).status_watch();
    let mut last = status.borrow().stats.frames_out;
    let mut times = Vec::new();
    while let Ok(Ok(())) = tokio::time::timeout_at(until.into(), status.changed()).await {
        let frames = status.borrow_and_update().stats.frames_out;
        if frames != last {
            last = frames;
            times.push(Instant::now());
        }
    }
    times
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_store_delays_no_other_robots_heartbeat_or_answer() {
    let d = TestDaemon::start(
        &[
            ("a", "emulator:speed=20,telemetry_hz=200"),
            ("b", "emulator:"),
            ("c", "emulator:"),
        ],
        None,
    )
    .await;
    for name in ["a", "b", "c"] {
        d.connected(name).await;
    }
    // Another process holds the database's write lock, as a backup or a slow disk would.
    let db = rusqlite::Connection::open(d.dir.join("waylink.db")).unwrap();
    db.execute_batch("BEGIN EXCLUSIVE").unwrap();
    let stalled_at = Instant::now();
    let heartbeats = {
        let until = stalled_at + STALL + Duration::from_millis(1500);
        sends(&d, "b", until)
    };
    let work = async {
        // Robot a's upload needs a store write: the writer blocks on the lock.
        let (code, body) = d.put_json("/api/robots/a/mission", &rectangle()).await;
        assert_eq!(code, StatusCode::ACCEPTED, "{body}");
        d.wait_for("a", 10, "ready", |s| {
            s.mission.state == MissionStateView::Ready
        })
        .await;
        assert_eq!(d.post("/api/robots/a/start").await.0, StatusCode::OK);
        let run = d
            .wait_for("a", 10, "running", |s| s.run_id.is_some())
            .await
            .run_id
            .unwrap();
        // A history read waits behind a's writes, so it shows the stall is real.
        let read = tokio::spawn({
            let store = d.store.clone();
            async move {
                let asked = Instant::now();
                store.runs(None).await.unwrap();
                asked.elapsed()
            }
        });
        let mut answers = Vec::new();
        while stalled_at.elapsed() < STALL - Duration::from_millis(300) {
            let asked = Instant::now();
            assert_eq!(d.get("/api/robots/c").await.0, StatusCode::OK);
            answers.push(("GET /api/robots/c", asked.elapsed()));
            let asked = Instant::now();
            assert_eq!(d.post("/api/robots/c/pause").await.0, StatusCode::CONFLICT);
            answers.push(("POST /api/robots/c/pause", asked.elapsed()));
        }
        let asked = Instant::now();
        let (code, body) = d
            .put_json(
                "/api/robots/c/mission",
                &json!({"waypoints": [{"x": 0, "y": 0}, {"x": 100, "y": 0}]}),
            )
            .await;
        assert_eq!(code, StatusCode::ACCEPTED, "{body}");
        answers.push(("PUT /api/robots/c/mission", asked.elapsed()));
        // The stall itself: the lock is held for STALL, then released.
        tokio::time::sleep_until((stalled_at + STALL).into()).await;
        db.execute_batch("COMMIT").unwrap();
        (answers, read.await.unwrap(), run)
    };
    let (heartbeats, (answers, read, run)) = tokio::join!(heartbeats, work);
    assert!(
        read >= STALL - Duration::from_millis(500),
        "the history read took {read:?}: the store was not stalled"
    );
    for (what, took) in &answers {
        assert!(
            *took <= SLACK,
            "{what} took {took:?} while the store was stalled"
        );
    }
    assert!(
        heartbeats.len() >= 3,
        "{} heartbeats of b",
        heartbeats.len()
    );
    let worst_answer = answers.iter().map(|(_, took)| *took).max().unwrap();
    let worst_gap = heartbeats
        .windows(2)
        .map(|pair| (pair[1] - pair[0]).abs_diff(Duration::from_secs(1)))
        .max()
        .unwrap();
    println!(
        "store stalled {read:?}: {} answers of robot c, the slowest {worst_answer:?}; robot b's heartbeats at most {worst_gap:?} off 1 s",
        answers.len()
    );
    for pair in heartbeats.windows(2) {
        let gap = pair[1] - pair[0];
        assert!(
            gap.abs_diff(Duration::from_secs(1)) <= SLACK,
            "robot b's heartbeats {gap:?} apart during the stall"
        );
    }
    assert_eq!(d.session("b").status().link, LinkState::Connected);
    // Nothing robot a decided during the stall was lost: its run is recorded and stored.
    d.wait_for("a", 30, "completed", |s| {
        s.mission.state == MissionStateView::Completed
    })
    .await;
    let report = d
        .store
        .run(run.to_string())
        .await
        .unwrap()
        .expect("the run is stored");
    assert!(
        report.report().unwrap().recording.is_some(),
        "the run was recorded"
    );
    let mission = d.session("a").mission().unwrap();
    assert_eq!(
        d.store.mission(mission.mission_id).await.unwrap(),
        Some((*mission).clone())
    );
}

#[tokio::test]
async fn a_damaged_run_is_listed_marked_damaged_and_counted() {
    let d = TestDaemon::start(&[("emu", "emulator:")], None).await;
    let db = rusqlite::Connection::open(d.dir.join("waylink.db")).unwrap();
    db.execute(
        "INSERT INTO runs VALUES ('r1', 'emu', 1, 'completed', 10, 20, '{broken')",
        [],
    )
    .unwrap();
    // A report whose metrics were stored as null (NaN telemetry before the scorer skipped it).
    db.execute(
        "INSERT INTO runs VALUES ('r2', 'emu', 1, 'completed', 30, 40, '{\"metrics\":{\"samples\":1,\"avg_cross_track_error_mm\":null}}')",
        [],
    )
    .unwrap();
    for uri in ["/api/runs", "/api/robots/emu/runs"] {
        let (code, body) = d.get(uri).await;
        assert_eq!(code, StatusCode::OK, "{uri}: {body}");
        let runs = body.as_array().unwrap();
        assert_eq!(runs.len(), 2, "{uri}: {body}");
        for (run, id, started) in [(&runs[0], "r1", 10), (&runs[1], "r2", 30)] {
            assert_eq!(run["id"], id, "{uri}: {body}");
            assert_eq!(run["robot"], "emu");
            assert_eq!(run["outcome"], "completed");
            assert_eq!(run["started_at_ms"], started);
            let damaged = run["damaged"].as_str().expect("marked damaged");
            assert!(damaged.contains("does not read back"), "{damaged}");
            assert!(!damaged.contains(&*d.dir.to_string_lossy()), "{damaged}");
        }
    }
    let (code, run) = d.get("/api/runs/r1").await;
    assert_eq!(code, StatusCode::OK, "{run}");
    assert!(run["damaged"].is_string(), "{run}");
    assert_eq!(run["ended_at_ms"], 20);
    let (_, metrics) = d.call(axum::http::Method::GET, "/metrics", None, "").await;
    let text = metrics
        .as_str()
        .map(str::to_string)
        .unwrap_or_else(|| metrics.to_string());
    assert!(text.contains("waylink_store_damaged_runs 2"), "{text}");
    // A damaged run can still be deleted.
    assert_eq!(
        d.call(axum::http::Method::DELETE, "/api/runs/r1", None, "")
            .await
            .0,
        StatusCode::NO_CONTENT
    );
    assert_eq!(d.get("/api/runs/r1").await.0, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn an_empty_database_file_is_refused_at_start() {
    let dir = temp_dir("empty-db");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("waylink.db"), b"").unwrap();
    let error = waylinkd::server::Daemon::start(&settings(&[], &dir, None))
        .await
        .err()
        .expect("refused")
        .to_string();
    assert!(error.contains("waylink.db is empty (0 bytes)"), "{error}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test]
async fn a_missing_database_beside_recordings_is_reported_degraded() {
    let dir = temp_dir("lost-db");
    std::fs::create_dir_all(dir.join("recordings")).unwrap();
    std::fs::write(dir.join("recordings").join("r1.mcap"), b"old run").unwrap();
    let d = TestDaemon::start_in(dir, &[("emu", "emulator:")], None, |_| {}).await;
    let (code, health) = d.get("/healthz").await;
    assert_eq!(code, StatusCode::OK);
    assert_eq!(health["status"], "degraded", "{health}");
    let reason = health["reasons"][0].as_str().unwrap();
    assert!(reason.contains("1 recording"), "{reason}");
}

/// Waits (at most 10 s) until `/healthz` says `status`.
async fn health_becomes(d: &TestDaemon, status: &str) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let (_, health) = d.get("/healthz").await;
        if health["status"] == status {
            return health;
        }
        assert!(Instant::now() < deadline, "health is still {health}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn a_stalled_store_holds_writes_and_the_events_behind_them_in_order() {
    use std::sync::Arc;
    use std::sync::atomic::Ordering;
    use waylinkd::ids::RunId;
    use waylinkd::session::effect::{Persist, RecordEntry};
    use waylinkd::session::outbox::Outbox;
    use waylinkd::session::status::{LinkState, SessionEvent};
    use waylinkd::store::Store;

    let dir = TempDir::new("outbox");
    let store = Store::open_with_queue(&dir.0, None, 1).unwrap();
    let (events, mut viewer) = tokio::sync::broadcast::channel(16);
    let mut outbox = Outbox::new(store.clone(), events);
    let link_event = |n: u64| Persist::LinkEvent {
        robot: "r1".into(),
        state: LinkState::Lost,
        reason: Some(format!("event {n}")),
        at_ms: n,
    };
    let db = rusqlite::Connection::open(dir.0.join("waylink.db")).unwrap();
    db.execute_batch("BEGIN EXCLUSIVE").unwrap();
    // The writer blocks on the first write; the queue holds one more; the rest wait here.
    let mut pushed = 0;
    while !outbox.is_waiting() {
        assert!(pushed < 10, "the outbox never held a write");
        outbox.push(link_event(pushed));
        pushed += 1;
    }
    outbox.push(link_event(pushed));
    pushed += 1;
    let event = Arc::new(SessionEvent::Link {
        state: LinkState::Lost,
        reason: None,
    });
    outbox.publish(event.clone());
    outbox.push(Persist::Record {
        run: RunId::new(1, 1),
        at_ns: 0,
        entry: RecordEntry::Rx(vec![0]),
    });
    assert!(
        viewer.try_recv().is_err(),
        "the event waits behind the writes decided before it"
    );
    assert_eq!(store.stats().dropped_records.load(Ordering::Relaxed), 1);
    db.execute_batch("COMMIT").unwrap();
    tokio::time::timeout(Duration::from_secs(10), async {
        while outbox.is_waiting() {
            let permit = outbox.room().await.expect("the writer runs");
            outbox.send_held(permit);
        }
    })
    .await
    .expect("the held writes were taken");
    assert!(Arc::ptr_eq(&viewer.try_recv().unwrap(), &event));
    let stored = store.link_events("r1".into()).await.unwrap();
    let reasons: Vec<_> = stored.iter().map(|(_, r)| r.clone().unwrap()).collect();
    let expected: Vec<_> = (0..pushed).map(|n| format!("event {n}")).collect();
    assert_eq!(reasons, expected, "every write stored, in order");
    assert_eq!(store.stats().write_errors.load(Ordering::Relaxed), 0);
}

#[tokio::test]
async fn a_run_finished_on_a_full_disk_is_shown_not_saved_and_saved_on_retry() {
    let d = TestDaemon::start_with(
        &[("emu", "emulator:speed=20,telemetry_hz=200")],
        None,
        |s| s.database_max_bytes = Some(1 << 20),
    )
    .await;
    d.connected("emu").await;
    let (code, body) = d.put_json("/api/robots/emu/mission", &rectangle()).await;
    assert_eq!(code, StatusCode::ACCEPTED, "{body}");
    d.wait_for("emu", 10, "ready", |s| {
        s.mission.state == MissionStateView::Ready
    })
    .await;
    // Another program fills the database up to its limit while the robot drives.
    let filler = rusqlite::Connection::open(d.dir.join("waylink.db")).unwrap();
    filler
        .execute_batch(
            "CREATE TABLE filler (b BLOB); INSERT INTO filler VALUES (zeroblob(2097152));",
        )
        .unwrap();
    assert_eq!(d.post("/api/robots/emu/start").await.0, StatusCode::OK);
    let run = d
        .wait_for("emu", 10, "running", |s| s.run_id.is_some())
        .await
        .run_id
        .unwrap()
        .to_string();
    d.wait_for("emu", 30, "completed", |s| {
        s.mission.state == MissionStateView::Completed && s.run_id.is_none()
    })
    .await;
    let (code, runs) = d.get("/api/runs").await;
    assert_eq!(code, StatusCode::OK, "{runs}");
    let listed = runs
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["id"] == run.as_str())
        .unwrap_or_else(|| panic!("run {run} is listed: {runs}"));
    assert_eq!(listed["saved"], false, "{listed}");
    let reason = listed["not_saved"].as_str().unwrap();
    assert!(reason.contains("full"), "{reason}");
    let (code, report) = d.get(&format!("/api/runs/{run}")).await;
    assert_eq!(code, StatusCode::OK);
    assert_eq!(
        (report["saved"].clone(), report["outcome"].clone()),
        (json!(false), json!("completed"))
    );
    let health = health_becomes(&d, "degraded").await;
    assert!(
        health["reasons"][0]
            .as_str()
            .unwrap()
            .contains("1 finished run(s) not saved"),
        "{health}"
    );
    let (_, metrics) = d.get("/metrics").await;
    assert!(
        metrics
            .as_str()
            .unwrap()
            .contains("waylink_store_unsaved_runs 1"),
        "{metrics}"
    );
    // Room again: the writer's retry stores the report.
    filler.execute_batch("DELETE FROM filler").unwrap();
    health_becomes(&d, "ok").await;
    let (code, report) = d.get(&format!("/api/runs/{run}")).await;
    assert_eq!(code, StatusCode::OK);
    assert!(report.get("saved").is_none(), "{report}");
    assert_eq!(report["recording"], format!("{run}.mcap"));
    let stored = rusqlite::Connection::open(d.dir.join("waylink.db"))
        .unwrap()
        .query_row("SELECT COUNT(*) FROM runs WHERE id = ?1", [&run], |row| {
            row.get::<_, i64>(0)
        })
        .unwrap();
    assert_eq!(stored, 1, "the report is in the database");
}

#[tokio::test]
async fn a_recording_without_a_run_is_named_in_the_log_and_in_healthz_at_start() {
    use waylinkd::ids::{MissionId, RunId};
    use waylinkd::runs::{RunOutcome, RunScorer};
    let dir = temp_dir("orphan");
    std::fs::create_dir_all(dir.join("recordings")).unwrap();
    let mut db = waylinkd::store::db::Database::open(&dir, None).unwrap();
    let path = vec![
        waylink_firmware::Point { x: 0.0, y: 0.0 },
        waylink_firmware::Point { x: 100.0, y: 0.0 },
    ];
    let report = RunScorer::new(RunId::new(5, 1), "emu", MissionId::new(1), path, 40.0, 5).finish(
        RunOutcome::Completed,
        None,
        None,
        6,
    );
    db.add_run(&report).unwrap();
    drop(db);
    // The stored run's recording, and one of a run the daemon never ended (a kill -9).
    let stored = format!("{}.mcap", report.id);
    std::fs::write(dir.join("recordings").join(&stored), b"mcap").unwrap();
    std::fs::write(dir.join("recordings/0019b1a2c3d4e5f6a.mcap"), b"mcap").unwrap();
    let d = TestDaemon::start_in(dir, &[("emu", "emulator:")], None, |_| {}).await;
    let (code, health) = d.get("/healthz").await;
    assert_eq!(code, StatusCode::OK);
    assert_eq!(health["status"], "degraded", "{health}");
    let reason = health["reasons"][0].as_str().unwrap();
    assert!(
        reason.starts_with("1 recording(s) in the recordings folder belong to no stored run"),
        "{reason}"
    );
    assert!(reason.contains("0019b1a2c3d4e5f6a.mcap"), "{reason}");
    assert!(!reason.contains(&stored), "{reason}");
}

#[tokio::test]
async fn an_upload_the_full_history_cannot_keep_answers_507_and_sends_nothing() {
    let d = TestDaemon::start_with(
        &[("emu", "emulator:speed=20,telemetry_hz=200")],
        None,
        |s| s.database_max_bytes = Some(1 << 20),
    )
    .await;
    d.connected("emu").await;
    // Another program fills the database up to its limit.
    let filler = rusqlite::Connection::open(d.dir.join("waylink.db")).unwrap();
    filler
        .execute_batch(
            "CREATE TABLE filler (b BLOB); INSERT INTO filler VALUES (zeroblob(2097152));",
        )
        .unwrap();
    // The first upload finds the database full (its waypoints need pages the limit does not
    // give): its mission is held, and /healthz says so.
    let zigzag: Vec<_> = (0..300)
        .map(|i| json!({"x": 200 + (i % 20) * 20, "y": 200 + (i / 20) * 20}))
        .collect();
    let (code, first) = d
        .put_json("/api/robots/emu/mission", &json!({ "waypoints": zigzag }))
        .await;
    assert_eq!(code, StatusCode::ACCEPTED, "{first}");
    let first = first["mission_id"].as_str().unwrap().to_string();
    let health = health_becomes(&d, "degraded").await;
    let reason = health["reasons"][0].as_str().unwrap();
    assert!(
        reason.starts_with("1 uploaded mission(s) not stored") && reason.contains("full"),
        "{health}"
    );
    d.wait_for("emu", 10, "ready", |s| {
        s.mission.state == MissionStateView::Ready
    })
    .await;
    // Every further upload is refused before anything goes to the robot.
    let (code, body) = d
        .put_json(
            "/api/robots/emu/mission",
            &json!({"waypoints": [{"x": 200, "y": 200}, {"x": 300, "y": 200}]}),
        )
        .await;
    assert_eq!(code, StatusCode::INSUFFICIENT_STORAGE, "{body}");
    let error = body["error"].as_str().unwrap();
    assert!(error.contains("nothing was sent to the robot"), "{error}");
    let status = d.session("emu").status();
    let upload = status.mission.upload.unwrap();
    assert_eq!(upload.mission_id.to_string(), first, "no new upload");
    // Room again: the held mission is stored on retry, and uploads are taken again.
    filler.execute_batch("DELETE FROM filler").unwrap();
    health_becomes(&d, "ok").await;
    let stored: i64 = filler
        .query_row("SELECT COUNT(*) FROM missions", [], |row| row.get(0))
        .unwrap();
    assert_eq!(stored, 1, "the held mission is in the database");
    let (code, body) = d.put_json("/api/robots/emu/mission", &rectangle()).await;
    assert_eq!(code, StatusCode::ACCEPTED, "{body}");
}
