//! The daemon's run history: an SQLite database (`waylink.db` in the data directory) holding
//! the missions it uploaded (exact waypoint lists with ids and CRCs), the run reports, upload
//! outcomes and link events.
//!
//! Every write is one transaction; the database runs in WAL mode with full synchronisation, so
//! a kill -9 at any moment loses nothing committed and leaves no corruption. The schema is
//! versioned (`PRAGMA user_version`) and migrated forward at open; the integrity is checked at
//! open too.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rusqlite::{Connection, OptionalExtension, params};
use waylink_robot::control::Point;

use crate::runs::RunReport;

/// Why the store failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The data directory could not be created.
    #[error("{path}: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// SQLite failed.
    #[error("database {path}: {source}")]
    Sqlite {
        /// The database file.
        path: PathBuf,
        /// Cause.
        source: rusqlite::Error,
    },
    /// The integrity check found damage.
    #[error("database {path} failed its integrity check: {report}")]
    Corrupt {
        /// The database file.
        path: PathBuf,
        /// What SQLite reported.
        report: String,
    },
}

/// A mission the daemon uploaded.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StoredMission {
    /// Mission id.
    pub mission_id: u32,
    /// CRC-32 of the waypoints as sent.
    pub crc: u32,
    /// The waypoints, mm.
    pub waypoints: Vec<Point>,
}

/// Schema migrations, in order; migration `i` takes the schema from version `i` to `i + 1`.
const MIGRATIONS: &[&str] = &["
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
"];

/// Schema version this build writes.
pub const SCHEMA_VERSION: usize = MIGRATIONS.len();

/// An upload outcome, as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct UploadRecord {
    /// Robot name.
    pub robot: String,
    /// Mission id.
    pub mission_id: u32,
    /// `completed` or `failed`.
    pub outcome: String,
    /// Why it failed.
    pub error: Option<String>,
    /// Time taken, ms.
    pub elapsed_ms: Option<u64>,
}

/// The data directory's database.
pub struct Store {
    path: PathBuf,
    recordings: PathBuf,
    db: Mutex<Connection>,
}

fn now_ms() -> i64 {
    crate::clock::unix_time().as_millis() as i64
}

impl Store {
    /// Opens (creating if needed) `waylink.db` in the data directory `root`, migrates it and
    /// checks its integrity.
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        let recordings = root.join("recordings");
        std::fs::create_dir_all(&recordings).map_err(|source| StoreError::Io {
            path: recordings.clone(),
            source,
        })?;
        let path = root.join("waylink.db");
        let sqlite = |source| StoreError::Sqlite {
            path: path.clone(),
            source,
        };
        let mut db = Connection::open(&path).map_err(sqlite)?;
        db.pragma_update(None, "journal_mode", "WAL")
            .map_err(sqlite)?;
        db.pragma_update(None, "synchronous", "FULL")
            .map_err(sqlite)?;
        db.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(sqlite)?;
        let report: String = db
            .query_row("PRAGMA integrity_check", [], |row| row.get(0))
            .map_err(sqlite)?;
        if report != "ok" {
            return Err(StoreError::Corrupt { path, report });
        }
        let version: usize = db
            .query_row("PRAGMA user_version", [], |row| row.get(0))
            .map_err(sqlite)?;
        for (index, migration) in MIGRATIONS.iter().enumerate().skip(version) {
            let tx = db.transaction().map_err(sqlite)?;
            tx.execute_batch(migration).map_err(sqlite)?;
            tx.pragma_update(None, "user_version", index + 1)
                .map_err(sqlite)?;
            tx.commit().map_err(sqlite)?;
            tracing::info!(path = %path.display(), version = index + 1, "database migrated");
        }
        Ok(Self {
            path,
            recordings,
            db: Mutex::new(db),
        })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The directory of the runs' MCAP recordings.
    pub fn recordings_dir(&self) -> &Path {
        &self.recordings
    }

    fn with<T>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>,
    ) -> Result<T, StoreError> {
        let mut db = self.db.lock().expect("store lock");
        f(&mut db).map_err(|source| StoreError::Sqlite {
            path: self.path.clone(),
            source,
        })
    }

    /// Stores a finished run.
    pub fn add_run(&self, report: &RunReport) -> Result<(), StoreError> {
        let json = serde_json::to_string(&report).expect("run reports serialise");
        let outcome = serde_json::to_value(report.outcome)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        let mission_id = i64::from_str_radix(&report.mission_id, 16).unwrap_or(0);
        self.with(|db| {
            let tx = db.transaction()?;
            tx.execute(
                "INSERT OR REPLACE INTO runs (id, robot, mission_id, outcome, started_at_ms, ended_at_ms, report) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                params![report.id, report.robot, mission_id, outcome, report.started_at_ms as i64, report.ended_at_ms as i64, json],
            )?;
            tx.commit()
        })
    }

    fn reports(&self, sql: &str, args: &[&dyn rusqlite::ToSql]) -> Vec<RunReport> {
        let rows = self.with(|db| {
            let mut statement = db.prepare(sql)?;
            let rows = statement.query_map(args, |row| row.get::<_, String>(0))?;
            rows.collect::<rusqlite::Result<Vec<String>>>()
        });
        match rows {
            Ok(rows) => rows
                .iter()
                .filter_map(|json| serde_json::from_str(json).ok())
                .collect(),
            Err(error) => {
                tracing::error!(%error, "cannot read runs");
                Vec::new()
            }
        }
    }

    /// Every run, oldest first, optionally of one robot.
    pub fn runs(&self, robot: Option<&str>) -> Vec<RunReport> {
        match robot {
            Some(name) => self.reports(
                "SELECT report FROM runs WHERE robot = ?1 ORDER BY started_at_ms, id",
                &[&name],
            ),
            None => self.reports("SELECT report FROM runs ORDER BY started_at_ms, id", &[]),
        }
    }

    /// One run.
    pub fn run(&self, id: &str) -> Option<RunReport> {
        self.reports("SELECT report FROM runs WHERE id = ?1", &[&id])
            .pop()
    }

    /// Deletes a run and its recording; false if there was none.
    pub fn delete_run(&self, id: &str) -> Result<bool, StoreError> {
        let recording = self.run(id).and_then(|r| r.recording);
        let deleted = self.with(|db| {
            db.execute("DELETE FROM runs WHERE id = ?1", [id])
                .map(|n| n > 0)
        })?;
        if let Some(file) = recording {
            let _ = std::fs::remove_file(self.recordings.join(file));
        }
        Ok(deleted)
    }

    /// Number of stored runs.
    pub fn run_count(&self) -> usize {
        self.with(|db| db.query_row("SELECT COUNT(*) FROM runs", [], |row| row.get::<_, i64>(0)))
            .unwrap_or(0) as usize
    }

    /// Stores an uploaded mission.
    pub fn add_mission(&self, mission: StoredMission) -> Result<(), StoreError> {
        let waypoints = serde_json::to_string(&mission.waypoints).expect("waypoints serialise");
        self.with(|db| {
            db.execute(
                "INSERT OR REPLACE INTO missions (mission_id, crc, waypoints, created_at_ms) VALUES (?1, ?2, ?3, ?4)",
                params![i64::from(mission.mission_id), i64::from(mission.crc), waypoints, now_ms()],
            )
            .map(|_| ())
        })
    }

    /// A mission uploaded earlier, by id.
    pub fn mission(&self, mission_id: u32) -> Option<StoredMission> {
        let row = self.with(|db| {
            db.query_row(
                "SELECT crc, waypoints FROM missions WHERE mission_id = ?1",
                [i64::from(mission_id)],
                |row| Ok((row.get::<_, i64>(0)?, row.get::<_, String>(1)?)),
            )
            .optional()
        });
        let (crc, waypoints) = row.ok().flatten()?;
        Some(StoredMission {
            mission_id,
            crc: crc as u32,
            waypoints: serde_json::from_str(&waypoints).ok()?,
        })
    }

    /// Records an upload outcome.
    pub fn add_upload(&self, record: &UploadRecord) -> Result<(), StoreError> {
        self.with(|db| {
            db.execute(
                "INSERT INTO uploads (robot, mission_id, outcome, error, elapsed_ms, at_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![record.robot, i64::from(record.mission_id), record.outcome, record.error, record.elapsed_ms.map(|v| v as i64), now_ms()],
            )
            .map(|_| ())
        })
    }

    /// The upload outcomes of a robot, oldest first.
    pub fn uploads(&self, robot: &str) -> Vec<UploadRecord> {
        self.with(|db| {
            let mut statement = db.prepare("SELECT mission_id, outcome, error, elapsed_ms FROM uploads WHERE robot = ?1 ORDER BY id")?;
            let rows = statement.query_map([robot], |row| {
                Ok(UploadRecord {
                    robot: robot.to_string(),
                    mission_id: row.get::<_, i64>(0)? as u32,
                    outcome: row.get(1)?,
                    error: row.get(2)?,
                    elapsed_ms: row.get::<_, Option<i64>>(3)?.map(|v| v as u64),
                })
            })?;
            rows.collect()
        })
        .unwrap_or_default()
    }

    /// Records a link state change.
    pub fn add_link_event(
        &self,
        robot: &str,
        state: &str,
        reason: Option<&str>,
    ) -> Result<(), StoreError> {
        self.with(|db| {
            db.execute(
                "INSERT INTO link_events (robot, state, reason, at_ms) VALUES (?1, ?2, ?3, ?4)",
                params![robot, state, reason, now_ms()],
            )
            .map(|_| ())
        })
    }

    /// Link state changes of a robot, oldest first: (state, reason).
    pub fn link_events(&self, robot: &str) -> Vec<(String, Option<String>)> {
        self.with(|db| {
            let mut statement =
                db.prepare("SELECT state, reason FROM link_events WHERE robot = ?1 ORDER BY id")?;
            let rows = statement.query_map([robot], |row| Ok((row.get(0)?, row.get(1)?)))?;
            rows.collect()
        })
        .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::{RunOutcome, RunScorer};

    fn temp() -> PathBuf {
        std::env::temp_dir().join(format!("waylink-store-{}", rand::random::<u64>()))
    }

    #[test]
    fn runs_missions_uploads_and_link_events_survive_a_reopen() {
        let dir = temp();
        let path = vec![Point { x: 0.0, y: 0.0 }, Point { x: 100.0, y: 0.0 }];
        let id = {
            let store = Store::open(&dir).unwrap();
            store
                .add_mission(StoredMission {
                    mission_id: 0xdead_beef,
                    crc: 0x1234_5678,
                    waypoints: path.clone(),
                })
                .unwrap();
            let report = RunScorer::new("emu", 0xdead_beef, path.clone(), 40.0, 5).finish(
                RunOutcome::Completed,
                None,
                6,
            );
            let id = report.id.clone();
            store.add_run(&report).unwrap();
            store
                .add_upload(&UploadRecord {
                    robot: "emu".into(),
                    mission_id: 7,
                    outcome: "failed".into(),
                    error: Some("timeout".into()),
                    elapsed_ms: None,
                })
                .unwrap();
            store.add_link_event("emu", "lost", Some("silent")).unwrap();
            id
        };
        let store = Store::open(&dir).unwrap();
        assert_eq!(store.runs(Some("emu")).len(), 1);
        assert!(store.runs(Some("other")).is_empty());
        assert_eq!(store.run(&id).unwrap().mission_id, "deadbeef");
        let mission = store.mission(0xdead_beef).unwrap();
        assert_eq!((mission.crc, mission.waypoints), (0x1234_5678, path));
        assert_eq!(store.uploads("emu")[0].error.as_deref(), Some("timeout"));
        assert_eq!(
            store.link_events("emu"),
            vec![("lost".to_string(), Some("silent".to_string()))]
        );
        assert!(store.delete_run(&id).unwrap());
        assert!(!store.delete_run(&id).unwrap());
        assert_eq!(store.run_count(), 0);
        drop(store);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_schema_is_versioned_and_migrated_once() {
        let dir = temp();
        drop(Store::open(&dir).unwrap());
        let db = Connection::open(dir.join("waylink.db")).unwrap();
        let version: usize = db
            .query_row("PRAGMA user_version", [], |row| row.get(0))
            .unwrap();
        assert_eq!(version, SCHEMA_VERSION);
        drop(db);
        drop(Store::open(&dir).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_damaged_database_is_refused_with_the_reason() {
        let dir = temp();
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("waylink.db"),
            b"this is not a database, just sixteen+ bytes of junk",
        )
        .unwrap();
        let error = Store::open(&dir).err().expect("refused");
        assert!(error.to_string().contains("waylink.db"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
