//! What the daemon keeps in its data directory: the missions it uploaded (so a run can be
//! scored again after a daemon restart) and the finished run reports. Each is one JSON file,
//! written to a temporary name, synced and renamed, so a crash never leaves a torn file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use waylink_robot::control::Point;

use crate::runs::RunReport;

/// Why the store failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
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

/// The data directory.
pub struct Store {
    root: PathBuf,
    runs: Mutex<Vec<RunReport>>,
    missions: Mutex<HashMap<u32, StoredMission>>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    use std::io::Write;
    let tmp = path.with_extension("tmp");
    let mut file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    file.write_all(bytes).map_err(io(&tmp))?;
    file.sync_all().map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

fn load_dir<T: serde::de::DeserializeOwned>(dir: &Path) -> Result<Vec<T>, StoreError> {
    let mut items = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        if path.extension().is_none_or(|e| e != "json") {
            continue;
        }
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        match serde_json::from_str(&text) {
            Ok(item) => items.push(item),
            Err(error) => {
                tracing::warn!(path = %path.display(), %error, "skipping unreadable file")
            }
        }
    }
    Ok(items)
}

impl Store {
    /// Opens (creating if needed) the data directory `root` and loads what it holds.
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        for dir in ["runs", "missions"] {
            let path = root.join(dir);
            std::fs::create_dir_all(&path).map_err(io(&path))?;
        }
        let mut runs: Vec<RunReport> = load_dir(&root.join("runs"))?;
        runs.sort_by_key(|r| r.started_at_ms);
        let missions = load_dir::<StoredMission>(&root.join("missions"))?
            .into_iter()
            .map(|m| (m.mission_id, m))
            .collect();
        Ok(Self {
            root: root.to_path_buf(),
            runs: Mutex::new(runs),
            missions: Mutex::new(missions),
        })
    }

    /// The data directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Stores a finished run.
    pub fn add_run(&self, report: RunReport) -> Result<(), StoreError> {
        let path = self.root.join("runs").join(format!("{}.json", report.id));
        let bytes = serde_json::to_vec(&report).expect("run reports serialise");
        write_atomic(&path, &bytes)?;
        self.runs.lock().expect("store lock").push(report);
        Ok(())
    }

    /// Every run, oldest first, optionally of one robot.
    pub fn runs(&self, robot: Option<&str>) -> Vec<RunReport> {
        let runs = self.runs.lock().expect("store lock");
        runs.iter()
            .filter(|r| robot.is_none_or(|name| r.robot == name))
            .cloned()
            .collect()
    }

    /// One run.
    pub fn run(&self, id: &str) -> Option<RunReport> {
        self.runs
            .lock()
            .expect("store lock")
            .iter()
            .find(|r| r.id == id)
            .cloned()
    }

    /// Number of stored runs.
    pub fn run_count(&self) -> usize {
        self.runs.lock().expect("store lock").len()
    }

    /// Stores an uploaded mission.
    pub fn add_mission(&self, mission: StoredMission) -> Result<(), StoreError> {
        let path = self
            .root
            .join("missions")
            .join(format!("{:08x}.json", mission.mission_id));
        let bytes = serde_json::to_vec(&mission).expect("missions serialise");
        write_atomic(&path, &bytes)?;
        self.missions
            .lock()
            .expect("store lock")
            .insert(mission.mission_id, mission);
        Ok(())
    }

    /// A mission uploaded earlier, by id.
    pub fn mission(&self, mission_id: u32) -> Option<StoredMission> {
        self.missions
            .lock()
            .expect("store lock")
            .get(&mission_id)
            .cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::{RunOutcome, RunScorer};

    #[test]
    fn runs_and_missions_survive_a_reopen() {
        let dir = std::env::temp_dir().join(format!("waylink-store-{}", rand::random::<u64>()));
        let path = vec![Point { x: 0.0, y: 0.0 }, Point { x: 100.0, y: 0.0 }];
        {
            let store = Store::open(&dir).unwrap();
            store
                .add_mission(StoredMission {
                    mission_id: 7,
                    crc: 1,
                    waypoints: path.clone(),
                })
                .unwrap();
            let report = RunScorer::new("emu", 7, path.clone(), 40.0, 5).finish(
                RunOutcome::Completed,
                None,
                6,
            );
            store.add_run(report).unwrap();
            std::fs::write(dir.join("runs").join("torn.json"), b"{\"id\":").unwrap();
        }
        let store = Store::open(&dir).unwrap();
        assert_eq!(store.runs(Some("emu")).len(), 1);
        assert!(store.runs(Some("other")).is_empty());
        assert_eq!(store.mission(7).unwrap().waypoints, path);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
