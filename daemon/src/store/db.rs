//! The run history database: SQLite (`waylink.db` in the data directory) holding the missions
//! the daemon uploaded (exact waypoint lists with ids and CRCs), the run reports, upload
//! outcomes, link events and odometry calibrations. Synchronous: only the store's writer thread calls it.
//!
//! Every write is one transaction; the database runs in WAL mode with full synchronisation, so
//! a kill -9 at any moment loses nothing committed and leaves no corruption. The schema is
//! versioned (`PRAGMA user_version`) and migrated forward at open; the integrity is checked at
//! open too.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use rusqlite::{Connection, OptionalExtension, params};

use super::StoreError;
use crate::calibration::Calibration;
use crate::ids::{Hex, MissionId};
use crate::mission::StoredMission;
use crate::runs::RunReport;
use crate::session::core::SHUT_DOWN;
use crate::session::effect::UploadRecord;
use crate::session::status::{LinkState, UploadState};

/// Schema migrations, in order; migration `i` takes the schema from version `i` to `i + 1`.
const MIGRATIONS: &[&str] = &[
    "
    CREATE TABLE missions (
        mission_id INTEGER PRIMARY KEY,
        crc INTEGER NOT NULL,
        waypoints TEXT NOT NULL,
        created_at_ms INTEGER NOT NULL
    );
    CREATE TABLE runs (
        id TEXT PRIMARY KEY,
        robot TEXT NOT NULL,
        mission_id INTEGER NOT NULL,
        outcome TEXT NOT NULL,
        started_at_ms INTEGER NOT NULL,
        ended_at_ms INTEGER NOT NULL,
        report TEXT NOT NULL
    );
    CREATE INDEX runs_by_robot ON runs (robot, started_at_ms);
    CREATE TABLE uploads (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        robot TEXT NOT NULL,
        mission_id INTEGER NOT NULL,
        outcome TEXT NOT NULL,
        error TEXT,
        elapsed_ms INTEGER,
        at_ms INTEGER NOT NULL
    );
    CREATE TABLE link_events (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        robot TEXT NOT NULL,
        state TEXT NOT NULL,
        reason TEXT,
        at_ms INTEGER NOT NULL
    );
",
    "
    CREATE TABLE calibrations (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        robot TEXT NOT NULL,
        created_at_ms INTEGER NOT NULL,
        body TEXT NOT NULL
    );
    CREATE INDEX calibrations_by_robot ON calibrations (robot, id);
",
    "
    ALTER TABLE missions ADD COLUMN start_added INTEGER NOT NULL DEFAULT 0;
",
];

/// Schema version this build writes.
pub const SCHEMA_VERSION: usize = MIGRATIONS.len();

/// `PRAGMA application_id` of a Waylink run history ("WLNK"), written at every open.
pub const APPLICATION_ID: i32 = 0x574c_4e4b;

/// The tables of the first schema, which a history of an older daemon (written before
/// [`APPLICATION_ID`]) is recognised by.
const TABLES: [&str; 4] = ["link_events", "missions", "runs", "uploads"];

/// The database file's name in the data directory.
pub const DATABASE_FILE: &str = "waylink.db";

/// The open database.
pub struct Database {
    db: Connection,
    damaged: HashSet<String>,
}

/// A stored run: its report, or what could be read of a row whose report does not read back.
#[derive(Debug, Clone, PartialEq)]
pub enum StoredRun {
    /// The report.
    Report(Box<RunReport>),
    /// A row whose report is damaged.
    Damaged(DamagedRun),
    /// A finished run the database refused (a full disk): kept in memory and retried.
    Unsaved {
        /// The report.
        report: Box<RunReport>,
        /// Why it is not saved yet.
        reason: String,
    },
}

impl StoredRun {
    /// The report, unless the row is damaged.
    pub fn report(&self) -> Option<&RunReport> {
        match self {
            Self::Report(report) | Self::Unsaved { report, .. } => Some(report),
            Self::Damaged(_) => None,
        }
    }

    /// The run's start, Unix ms, if known.
    pub fn started_at_ms(&self) -> Option<i64> {
        match self {
            Self::Report(report) | Self::Unsaved { report, .. } => {
                Some(report.started_at_ms as i64)
            }
            Self::Damaged(run) => run.started_at_ms,
        }
    }

    /// The run's id.
    pub fn id(&self) -> &str {
        match self {
            Self::Report(report) | Self::Unsaved { report, .. } => report.id.as_str(),
            Self::Damaged(run) => &run.id,
        }
    }
}

/// The readable columns of a run whose report does not read back (`GET /api/runs` lists it
/// with `damaged` set rather than leave it out).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DamagedRun {
    /// Run id.
    pub id: String,
    /// Robot name, if readable.
    pub robot: Option<String>,
    /// Mission id, if readable.
    pub mission_id: Option<i64>,
    /// Outcome as stored, if readable.
    pub outcome: Option<String>,
    /// Start, Unix ms, if readable.
    pub started_at_ms: Option<i64>,
    /// End, Unix ms, if readable.
    pub ended_at_ms: Option<i64>,
    /// Why the report does not read back.
    pub damaged: String,
}

/// Refuses a database that is not a Waylink run history this build can read: another
/// program's SQLite file (another application id, or none and other tables), or a history
/// of a newer schema. A new, empty database and a history written before the application id
/// pass.
fn check_history(db: &Connection) -> Result<(), StoreError> {
    let application: i32 = db.query_row("PRAGMA application_id", [], |row| row.get(0))?;
    let version: usize = db.query_row("PRAGMA user_version", [], |row| row.get(0))?;
    let mut statement = db.prepare(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name",
    )?;
    let tables = statement
        .query_map([], |row| row.get::<_, String>(0))?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    let ours = match application {
        APPLICATION_ID => true,
        0 if version == 0 => tables.is_empty(),
        0 => TABLES.iter().all(|table| tables.iter().any(|t| t == table)),
        _ => false,
    };
    if !ours {
        let found = if tables.is_empty() {
            "no tables".to_string()
        } else {
            format!("the tables {}", tables.join(", "))
        };
        return Err(StoreError::Corrupt(format!(
            "{DATABASE_FILE} is an SQLite database but not a Waylink run history (application id {application:#010x}, schema version {version}, {found}); move it away to start a new history"
        )));
    }
    if version > SCHEMA_VERSION {
        return Err(StoreError::Corrupt(format!(
            "{DATABASE_FILE} was written by a newer waylinkd (schema version {version}; this one reads up to {SCHEMA_VERSION}): run that version, or move the file away to start a new history"
        )));
    }
    Ok(())
}

fn read_calibration(id: u64, body: &str) -> Result<Calibration, StoreError> {
    serde_json::from_str(body).map_err(|e| corrupt(&format!("calibration {id}"), e))
}

fn corrupt(what: &str, error: impl std::fmt::Display) -> StoreError {
    StoreError::Corrupt(format!("{what}: {error}"))
}

impl Database {
    /// Opens (creating if needed) [`DATABASE_FILE`] in the data directory `root`, checks that
    /// it is a Waylink run history (its application id, schema version and tables), migrates it
    /// and checks its integrity.
    /// Refuses a file that exists but is empty (SQLite would take it for a new database),
    /// with or without a write-ahead log beside it. `max_bytes` caps the database's size: a
    /// write past it fails as on a full disk.
    pub fn open(root: &Path, max_bytes: Option<u64>) -> Result<Self, StoreError> {
        let path = root.join(DATABASE_FILE);
        let len = |path: &Path| std::fs::metadata(path).map(|m| m.len()).ok();
        let wal = root.join(format!("{DATABASE_FILE}-wal"));
        if len(&path) == Some(0) {
            // SQLite writes the database's first page before any write-ahead log, so an empty
            // file beside a log was cut off after the fact; opening it would replay the log
            // onto nothing and show an empty history.
            return Err(StoreError::Corrupt(match len(&wal).filter(|&n| n > 0) {
                Some(n) => format!(
                    "{DATABASE_FILE} is empty (0 bytes) but its write-ahead log {DATABASE_FILE}-wal holds {n} bytes: the database was truncated after an unclean stop; restore {DATABASE_FILE} from a backup, or move both files away to start a new history"
                ),
                None => format!(
                    "{DATABASE_FILE} is empty (0 bytes) where a run history was expected; move it away to start a new history"
                ),
            }));
        }
        let mut db = Connection::open(&path)?;
        db.pragma_update(None, "journal_mode", "WAL")?;
        db.pragma_update(None, "synchronous", "FULL")?;
        db.busy_timeout(std::time::Duration::from_secs(5))?;
        let report: String = db.query_row("PRAGMA integrity_check", [], |row| row.get(0))?;
        if report != "ok" {
            return Err(StoreError::Corrupt(format!(
                "the integrity check reported {report}"
            )));
        }
        check_history(&db)?;
        let version: usize = db.query_row("PRAGMA user_version", [], |row| row.get(0))?;
        for (index, migration) in MIGRATIONS.iter().enumerate().skip(version) {
            let tx = db.transaction()?;
            tx.execute_batch(migration)?;
            tx.pragma_update(None, "user_version", index + 1)?;
            tx.commit()?;
            tracing::info!(version = index + 1, "database migrated");
        }
        db.pragma_update(None, "application_id", APPLICATION_ID)?;
        if let Some(bytes) = max_bytes {
            let page: u64 = db.query_row("PRAGMA page_size", [], |row| row.get(0))?;
            db.pragma_update(None, "max_page_count", (bytes / page).max(1))?;
        }
        Ok(Self {
            db,
            damaged: HashSet::new(),
        })
    }

    /// Stores a finished run.
    pub fn add_run(&mut self, report: &RunReport) -> Result<(), StoreError> {
        let json = serde_json::to_string(&report).map_err(|e| corrupt("run report", e))?;
        let tx = self.db.transaction()?;
        tx.execute(
            "INSERT OR REPLACE INTO runs (id, robot, mission_id, outcome, started_at_ms, ended_at_ms, report) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![
                report.id.as_str(),
                report.robot,
                i64::from(report.mission_id.get()),
                report.outcome.as_str(),
                report.started_at_ms as i64,
                report.ended_at_ms as i64,
                json
            ],
        )?;
        tx.commit()?;
        Ok(())
    }

    /// The runs `sql` selects (`id, robot, mission_id, outcome, started_at_ms, ended_at_ms,
    /// report`); a row whose report does not read back comes as [`StoredRun::Damaged`], is
    /// remembered (see [`Self::damaged_runs`]) and warned of.
    fn reports(
        &mut self,
        sql: &str,
        args: &[&dyn rusqlite::ToSql],
    ) -> Result<Vec<StoredRun>, StoreError> {
        let mut statement = self.db.prepare(sql)?;
        let rows = statement.query_map(args, |row| {
            let text = |i| row.get::<_, Option<String>>(i).ok().flatten();
            let number = |i| row.get::<_, Option<i64>>(i).ok().flatten();
            let damaged = DamagedRun {
                id: text(0).unwrap_or_default(),
                robot: text(1),
                mission_id: number(2),
                outcome: text(3),
                started_at_ms: number(4),
                ended_at_ms: number(5),
                damaged: String::new(),
            };
            let report = match row.get::<_, String>(6) {
                Ok(json) => serde_json::from_str::<RunReport>(&json).map_err(|e| e.to_string()),
                Err(e) => Err(e.to_string()),
            };
            Ok((damaged, report))
        })?;
        let mut runs = Vec::new();
        for row in rows {
            let (mut damaged, report) = row?;
            match report {
                Ok(report) => {
                    self.damaged.remove(report.id.as_str());
                    runs.push(StoredRun::Report(Box::new(report)));
                }
                Err(reason) => {
                    tracing::warn!(run = %damaged.id, %reason, "a stored run report does not read back");
                    self.damaged.insert(damaged.id.clone());
                    damaged.damaged = format!("the stored report does not read back: {reason}");
                    runs.push(StoredRun::Damaged(damaged));
                }
            }
        }
        Ok(runs)
    }

    /// Every run, oldest first, optionally of one robot.
    pub fn runs(&mut self, robot: Option<&str>) -> Result<Vec<StoredRun>, StoreError> {
        const ALL: &str =
            "SELECT id, robot, mission_id, outcome, started_at_ms, ended_at_ms, report FROM runs";
        match robot {
            Some(name) => self.reports(
                &format!("{ALL} WHERE robot = ?1 ORDER BY started_at_ms, id"),
                &[&name],
            ),
            None => self.reports(&format!("{ALL} ORDER BY started_at_ms, id"), &[]),
        }
    }

    /// One run.
    pub fn run(&mut self, id: &str) -> Result<Option<StoredRun>, StoreError> {
        Ok(self
            .reports(
                "SELECT id, robot, mission_id, outcome, started_at_ms, ended_at_ms, report FROM runs WHERE id = ?1",
                &[&id],
            )?
            .pop())
    }

    /// Deletes a run; the deleted run, if there was one.
    pub fn delete_run(&mut self, id: &str) -> Result<Option<StoredRun>, StoreError> {
        let Some(run) = self.run(id)? else {
            return Ok(None);
        };
        self.db.execute("DELETE FROM runs WHERE id = ?1", [id])?;
        self.damaged.remove(id);
        Ok(Some(run))
    }

    /// Damaged runs found by the reads since the database was opened (and not deleted or
    /// read back whole since).
    pub fn damaged_runs(&self) -> usize {
        self.damaged.len()
    }

    /// For each robot whose latest run ended with the daemon's shutdown (interrupted, for
    /// [`SHUT_DOWN`]): that run's id and mission.
    pub fn left_at_shutdown(&self) -> Result<HashMap<String, (String, MissionId)>, StoreError> {
        let mut statement = self.db.prepare(
            "SELECT robot, id, mission_id, report FROM runs AS r WHERE outcome = 'interrupted' AND started_at_ms = (SELECT MAX(started_at_ms) FROM runs WHERE robot = r.robot)",
        )?;
        let rows = statement.query_map([], |row| {
            Ok((
                row.get::<_, String>(0)?,
                row.get::<_, String>(1)?,
                row.get::<_, i64>(2)?,
                row.get::<_, String>(3)?,
            ))
        })?;
        let mut left = HashMap::new();
        for row in rows {
            let (robot, id, mission, report) = row?;
            let reason = serde_json::from_str::<serde_json::Value>(&report)
                .ok()
                .and_then(|report| report["reason"].as_str().map(str::to_string));
            if reason.as_deref() == Some(SHUT_DOWN) {
                left.insert(robot, (id, MissionId::new(mission as u32)));
            }
        }
        Ok(left)
    }

    /// The ids of every stored run, damaged rows included.
    pub fn run_ids(&self) -> Result<HashSet<String>, StoreError> {
        let mut statement = self.db.prepare("SELECT id FROM runs")?;
        let ids = statement.query_map([], |row| row.get::<_, String>(0))?;
        Ok(ids.collect::<rusqlite::Result<_>>()?)
    }

    /// Number of stored runs.
    pub fn run_count(&self) -> Result<usize, StoreError> {
        let count: i64 = self
            .db
            .query_row("SELECT COUNT(*) FROM runs", [], |row| row.get(0))?;
        Ok(count as usize)
    }

    /// Stores an uploaded mission, created at `at_ms` (Unix ms).
    pub fn add_mission(&mut self, mission: &StoredMission, at_ms: u64) -> Result<(), StoreError> {
        let waypoints =
            serde_json::to_string(&mission.waypoints).map_err(|e| corrupt("waypoints", e))?;
        self.db.execute(
            "INSERT OR REPLACE INTO missions (mission_id, crc, waypoints, created_at_ms, start_added) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![
                i64::from(mission.mission_id.get()),
                i64::from(mission.crc.0),
                waypoints,
                at_ms as i64,
                mission.start_added
            ],
        )?;
        Ok(())
    }

    /// A mission uploaded earlier, by id.
    pub fn mission(&self, mission_id: MissionId) -> Result<Option<StoredMission>, StoreError> {
        let row = self
            .db
            .query_row(
                "SELECT crc, waypoints, start_added FROM missions WHERE mission_id = ?1",
                [i64::from(mission_id.get())],
                |row| {
                    Ok((
                        row.get::<_, i64>(0)?,
                        row.get::<_, String>(1)?,
                        row.get::<_, bool>(2)?,
                    ))
                },
            )
            .optional()?;
        let Some((crc, waypoints, start_added)) = row else {
            return Ok(None);
        };
        Ok(Some(StoredMission {
            mission_id,
            crc: Hex(crc as u32),
            waypoints: serde_json::from_str(&waypoints)
                .map_err(|e| corrupt(&format!("mission {mission_id}"), e))?,
            start_added,
        }))
    }

    /// Records an upload outcome at `at_ms` (Unix ms).
    pub fn add_upload(&mut self, record: &UploadRecord, at_ms: u64) -> Result<(), StoreError> {
        self.db.execute(
            "INSERT INTO uploads (robot, mission_id, outcome, error, elapsed_ms, at_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![
                record.robot,
                i64::from(record.mission_id.get()),
                record.outcome.as_str(),
                record.error,
                record.elapsed_ms.map(|v| v as i64),
                at_ms as i64
            ],
        )?;
        Ok(())
    }

    /// The upload outcomes of a robot, oldest first.
    pub fn uploads(&self, robot: &str) -> Result<Vec<UploadRecord>, StoreError> {
        let mut statement = self.db.prepare(
            "SELECT mission_id, outcome, error, elapsed_ms FROM uploads WHERE robot = ?1 ORDER BY id",
        )?;
        let rows = statement.query_map([robot], |row| {
            Ok((
                row.get::<_, i64>(0)?,
                row.get::<_, String>(1)?,
                row.get::<_, Option<String>>(2)?,
                row.get::<_, Option<i64>>(3)?,
            ))
        })?;
        rows.map(|row| {
            let (mission_id, outcome, error, elapsed_ms) = row?;
            let outcome = match outcome.as_str() {
                "completed" => UploadState::Completed,
                "failed" => UploadState::Failed,
                other => return Err(corrupt("upload outcome", other)),
            };
            Ok(UploadRecord {
                robot: robot.to_string(),
                mission_id: MissionId::new(mission_id as u32),
                outcome,
                error,
                elapsed_ms: elapsed_ms.map(|v| v as u64),
            })
        })
        .collect()
    }

    /// Records a link state change at `at_ms` (Unix ms).
    pub fn add_link_event(
        &mut self,
        robot: &str,
        state: LinkState,
        reason: Option<&str>,
        at_ms: u64,
    ) -> Result<(), StoreError> {
        self.db.execute(
            "INSERT INTO link_events (robot, state, reason, at_ms) VALUES (?1, ?2, ?3, ?4)",
            params![robot, state.as_str(), reason, at_ms as i64],
        )?;
        Ok(())
    }

    /// Stores a new calibration and gives it its id (from 1, never reused).
    pub fn add_calibration(&mut self, calibration: &mut Calibration) -> Result<(), StoreError> {
        let tx = self.db.transaction()?;
        tx.execute(
            "INSERT INTO calibrations (robot, created_at_ms, body) VALUES (?1, ?2, '')",
            params![calibration.robot, calibration.created_at_ms as i64],
        )?;
        calibration.id = tx.last_insert_rowid() as u64;
        let body = serde_json::to_string(calibration).map_err(|e| corrupt("calibration", e))?;
        tx.execute(
            "UPDATE calibrations SET body = ?1 WHERE id = ?2",
            params![body, calibration.id as i64],
        )?;
        tx.commit()?;
        Ok(())
    }

    /// Stores a calibration's new state over its old one.
    pub fn save_calibration(&mut self, calibration: &Calibration) -> Result<(), StoreError> {
        let body = serde_json::to_string(calibration).map_err(|e| corrupt("calibration", e))?;
        let changed = self.db.execute(
            "UPDATE calibrations SET body = ?1 WHERE id = ?2",
            params![body, calibration.id as i64],
        )?;
        if changed == 0 {
            return Err(StoreError::Corrupt(format!(
                "calibration {} is not in the history",
                calibration.id
            )));
        }
        Ok(())
    }

    /// A calibration, by id.
    pub fn calibration(&self, id: u64) -> Result<Option<Calibration>, StoreError> {
        let body = self
            .db
            .query_row(
                "SELECT body FROM calibrations WHERE id = ?1",
                [id as i64],
                |row| row.get::<_, String>(0),
            )
            .optional()?;
        body.map(|body| read_calibration(id, &body)).transpose()
    }

    /// The calibrations of a robot, oldest first.
    pub fn calibrations(&self, robot: &str) -> Result<Vec<Calibration>, StoreError> {
        let mut statement = self
            .db
            .prepare("SELECT id, body FROM calibrations WHERE robot = ?1 ORDER BY id")?;
        let rows = statement.query_map([robot], |row| {
            Ok((row.get::<_, i64>(0)?, row.get::<_, String>(1)?))
        })?;
        rows.map(|row| {
            let (id, body) = row?;
            read_calibration(id as u64, &body)
        })
        .collect()
    }

    /// Link state changes of a robot, oldest first: (state, reason).
    pub fn link_events(&self, robot: &str) -> Result<Vec<(String, Option<String>)>, StoreError> {
        let mut statement = self
            .db
            .prepare("SELECT state, reason FROM link_events WHERE robot = ?1 ORDER BY id")?;
        let rows = statement.query_map([robot], |row| Ok((row.get(0)?, row.get(1)?)))?;
        Ok(rows.collect::<rusqlite::Result<_>>()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::RunId;
    use crate::runs::{RunOutcome, RunScorer};
    use waylink_firmware::Point;

    fn temp() -> std::path::PathBuf {
        std::env::temp_dir().join(format!(
            "waylink-db-{}-{}",
            std::process::id(),
            rand::random::<u64>()
        ))
    }

    #[test]
    fn runs_missions_uploads_and_link_events_survive_a_reopen() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        let path = vec![Point { x: 0.0, y: 0.0 }, Point { x: 100.0, y: 0.0 }];
        let mission = StoredMission::new(MissionId::new(0xdead_beef), &path);
        let from_robot = StoredMission {
            start_added: true,
            ..StoredMission::new(MissionId::new(0xfeed), &path)
        };
        let id = {
            let mut db = Database::open(&dir, None).unwrap();
            db.add_mission(&mission, 1).unwrap();
            db.add_mission(&from_robot, 1).unwrap();
            let report = RunScorer::new(
                RunId::new(5, 1),
                "emu",
                mission.mission_id,
                path.clone(),
                40.0,
                5,
            )
            .finish(RunOutcome::Completed, None, None, 6);
            db.add_run(&report).unwrap();
            db.add_upload(
                &UploadRecord {
                    robot: "emu".into(),
                    mission_id: MissionId::new(7),
                    outcome: UploadState::Failed,
                    error: Some("timeout".into()),
                    elapsed_ms: None,
                },
                2,
            )
            .unwrap();
            db.add_link_event("emu", LinkState::Lost, Some("silent"), 3)
                .unwrap();
            report.id
        };
        let mut db = Database::open(&dir, None).unwrap();
        assert_eq!(db.runs(Some("emu")).unwrap().len(), 1);
        assert!(db.runs(Some("other")).unwrap().is_empty());
        assert_eq!(
            db.run(id.as_str())
                .unwrap()
                .unwrap()
                .report()
                .unwrap()
                .mission_id,
            mission.mission_id
        );
        assert_eq!(db.mission(mission.mission_id).unwrap(), Some(mission));
        assert_eq!(db.mission(from_robot.mission_id).unwrap(), Some(from_robot));
        assert_eq!(db.mission(MissionId::new(1)).unwrap(), None);
        assert_eq!(
            db.uploads("emu").unwrap()[0].error.as_deref(),
            Some("timeout")
        );
        assert_eq!(
            db.link_events("emu").unwrap(),
            vec![("lost".to_string(), Some("silent".to_string()))]
        );
        assert!(db.delete_run(id.as_str()).unwrap().is_some());
        assert!(db.delete_run(id.as_str()).unwrap().is_none());
        assert_eq!(db.run_count().unwrap(), 0);
        drop(db);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn calibrations_are_numbered_saved_and_listed_per_robot_across_a_reopen() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        let mut first = crate::calibration::core::tests::calibration(2);
        {
            let mut db = Database::open(&dir, None).unwrap();
            db.add_calibration(&mut first).unwrap();
            let mut second = first.clone();
            db.add_calibration(&mut second).unwrap();
            assert_eq!((first.id, second.id), (1, 2));
            first.note = Some("run 1 (cw) did not complete".into());
            db.save_calibration(&first).unwrap();
            let mut other = first.clone();
            other.robot = "other".into();
            db.add_calibration(&mut other).unwrap();
            let unknown = Calibration {
                id: 9,
                ..first.clone()
            };
            assert!(db.save_calibration(&unknown).is_err());
        }
        let db = Database::open(&dir, None).unwrap();
        assert_eq!(db.calibration(1).unwrap(), Some(first));
        assert_eq!(db.calibration(4).unwrap(), None);
        let ids: Vec<u64> = db
            .calibrations("emu")
            .unwrap()
            .iter()
            .map(|c| c.id)
            .collect();
        assert_eq!(ids, [1, 2]);
        drop(db);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_history_of_the_first_schema_is_migrated_and_keeps_what_it_held() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        {
            let db = Connection::open(dir.join(DATABASE_FILE)).unwrap();
            db.execute_batch(MIGRATIONS[0]).unwrap();
            db.execute_batch(
                "INSERT INTO link_events (robot, state, reason, at_ms) VALUES ('emu', 'lost', NULL, 1);
                 INSERT INTO missions (mission_id, crc, waypoints, created_at_ms) VALUES (9, 4660, '[{\"x\":1.0,\"y\":2.0}]', 1);
                 PRAGMA user_version = 1;",
            )
            .unwrap();
        }
        let mut db = Database::open(&dir, None).unwrap();
        assert_eq!(db.link_events("emu").unwrap().len(), 1);
        // A mission stored before the start was kept: its points as given.
        let mission = StoredMission {
            mission_id: MissionId::new(9),
            crc: Hex(4660),
            waypoints: vec![Point { x: 1.0, y: 2.0 }],
            start_added: false,
        };
        assert_eq!(db.mission(MissionId::new(9)).unwrap(), Some(mission));
        let mut calibration = crate::calibration::core::tests::calibration(2);
        db.add_calibration(&mut calibration).unwrap();
        assert_eq!(db.calibrations("emu").unwrap(), [calibration]);
        drop(db);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_schema_is_versioned_and_migrated_once() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        drop(Database::open(&dir, None).unwrap());
        let db = Connection::open(dir.join(DATABASE_FILE)).unwrap();
        let version: usize = db
            .query_row("PRAGMA user_version", [], |row| row.get(0))
            .unwrap();
        assert_eq!(version, SCHEMA_VERSION);
        drop(db);
        drop(Database::open(&dir, None).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_damaged_database_is_refused_with_a_reason_that_names_no_path() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join(DATABASE_FILE),
            b"this is not a database, just sixteen+ bytes of junk",
        )
        .unwrap();
        let error = Database::open(&dir, None)
            .err()
            .expect("refused")
            .to_string();
        assert!(error.contains("not a database"), "{error}");
        assert!(!error.contains(&*dir.to_string_lossy()), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_empty_database_file_is_refused() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(DATABASE_FILE), b"").unwrap();
        let error = Database::open(&dir, None)
            .err()
            .expect("refused")
            .to_string();
        assert!(error.contains("waylink.db is empty (0 bytes)"), "{error}");
        assert_eq!(
            std::fs::metadata(dir.join(DATABASE_FILE)).unwrap().len(),
            0,
            "the file is left as found"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn refusal(dir: &Path) -> String {
        Database::open(dir, None)
            .err()
            .expect("refused")
            .to_string()
    }

    #[test]
    fn an_empty_database_file_beside_a_write_ahead_log_is_refused() {
        let (dir, cut) = (temp(), temp());
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::create_dir_all(&cut).unwrap();
        let mut db = Database::open(&dir, None).unwrap();
        let path = vec![Point { x: 0.0, y: 0.0 }, Point { x: 100.0, y: 0.0 }];
        for tag in [1, 2] {
            let report = RunScorer::new(
                RunId::new(5, tag),
                "emu",
                MissionId::new(1),
                path.clone(),
                40.0,
                5,
            )
            .finish(RunOutcome::Completed, None, None, 6);
            db.add_run(&report).unwrap();
        }
        // What a kill -9 leaves (the log not checkpointed), with the database then cut to 0.
        let wal = format!("{DATABASE_FILE}-wal");
        std::fs::copy(dir.join(&wal), cut.join(&wal)).unwrap();
        std::fs::write(cut.join(DATABASE_FILE), b"").unwrap();
        let error = refusal(&cut);
        assert!(
            error.contains(
                "waylink.db is empty (0 bytes) but its write-ahead log waylink.db-wal holds"
            ),
            "{error}"
        );
        assert_eq!(std::fs::metadata(cut.join(DATABASE_FILE)).unwrap().len(), 0);
        assert!(
            std::fs::metadata(cut.join(&wal)).unwrap().len() > 0,
            "the log is left as found"
        );
        drop(db);
        std::fs::remove_dir_all(&dir).unwrap();
        std::fs::remove_dir_all(&cut).unwrap();
    }

    #[test]
    fn another_programs_sqlite_file_is_refused_with_what_was_found() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        let foreign = Connection::open(dir.join(DATABASE_FILE)).unwrap();
        foreign
            .execute_batch(
                "CREATE TABLE photos (id INTEGER PRIMARY KEY, data BLOB); PRAGMA user_version = 3;",
            )
            .unwrap();
        drop(foreign);
        let error = refusal(&dir);
        assert!(
            error.contains("waylink.db is an SQLite database but not a Waylink run history (application id 0x00000000, schema version 3, the tables photos)"),
            "{error}"
        );
        let foreign = Connection::open(dir.join(DATABASE_FILE)).unwrap();
        foreign
            .execute_batch("PRAGMA application_id = 1234; PRAGMA user_version = 1;")
            .unwrap();
        drop(foreign);
        let error = refusal(&dir);
        assert!(error.contains("application id 0x000004d2"), "{error}");
        let tables: i64 = Connection::open(dir.join(DATABASE_FILE))
            .unwrap()
            .query_row("SELECT COUNT(*) FROM sqlite_master", [], |row| row.get(0))
            .unwrap();
        assert_eq!(tables, 1, "nothing was added to the foreign file");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_history_of_a_newer_schema_is_refused_and_an_older_daemons_is_taken() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        drop(Database::open(&dir, None).unwrap());
        let db = Connection::open(dir.join(DATABASE_FILE)).unwrap();
        // A history written before the application id was.
        db.execute_batch("PRAGMA application_id = 0").unwrap();
        drop(db);
        drop(Database::open(&dir, None).unwrap());
        let db = Connection::open(dir.join(DATABASE_FILE)).unwrap();
        let id: i32 = db
            .query_row("PRAGMA application_id", [], |row| row.get(0))
            .unwrap();
        assert_eq!(id, APPLICATION_ID, "stamped");
        db.execute_batch(&format!("PRAGMA user_version = {}", SCHEMA_VERSION + 1))
            .unwrap();
        drop(db);
        let error = refusal(&dir);
        assert!(error.contains("written by a newer waylinkd"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_damaged_report_is_listed_as_damaged_with_its_readable_columns() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        let mut db = Database::open(&dir, None).unwrap();
        db.db
            .execute(
                "INSERT INTO runs VALUES ('r1', 'emu', 1, 'completed', 5, 6, '{broken')",
                [],
            )
            .unwrap();
        let runs = db.runs(None).unwrap();
        let [StoredRun::Damaged(run)] = &runs[..] else {
            panic!("{runs:?}")
        };
        assert_eq!(
            (run.id.as_str(), run.robot.as_deref(), run.started_at_ms),
            ("r1", Some("emu"), Some(5))
        );
        assert!(run.damaged.contains("does not read back"), "{run:?}");
        assert_eq!(db.damaged_runs(), 1);
        assert!(db.delete_run("r1").unwrap().is_some());
        assert_eq!(db.damaged_runs(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
