//! The async shell of the procedure: loads a calibration from the store, lets the core decide,
//! carries out what it asks of the robot through the robot's session (set the start pose,
//! upload the square, start it; set the corrected geometry and wait for the robot's read-back)
//! and stores the calibration again. One step at a time, across every calibration; a task per
//! run under way watches the robot's status for the run's end.

use std::collections::{BTreeMap, HashSet};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::http::StatusCode;
use tokio::sync::oneshot;
use waylink_firmware::Point;
use waylink_protocol::{Command, Pose};

use super::core::{Calibration, CalibrationError, Previous, RunOrder, Setup, Step};
use super::geometry::{geometry_of, with_geometry};
use crate::api::error::ApiError;
use crate::api::robots::send_command;
use crate::clock::unix_time;
use crate::fleet::state::RobotView;
use crate::ids::MissionId;
use crate::session::status::{RobotStatus, UploadState};
use crate::session::task::{Request, SessionHandle};
use crate::store::Store;

/// Longest wait for the square's upload to complete.
const UPLOAD_WAIT: Duration = Duration::from_secs(30);
/// Longest wait for the robot to report a pose or parameters it was just given.
const REPORT_WAIT: Duration = Duration::from_secs(5);
/// How close the reported pose must come to the pose set, mm.
const POSE_SET_MM: f64 = 0.5;

impl From<CalibrationError> for ApiError {
    /// 422 for bad setups and measurements, 409 for a step out of turn or a robot that cannot
    /// take it now.
    fn from(error: CalibrationError) -> Self {
        let status = match &error {
            CalibrationError::Setup(_)
            | CalibrationError::DoesNotFit(_)
            | CalibrationError::Measurement(_)
            | CalibrationError::Umbmark(_) => StatusCode::UNPROCESSABLE_ENTITY,
            CalibrationError::Robot(_) | CalibrationError::State(_) => StatusCode::CONFLICT,
        };
        ApiError::new(status, error.to_string())
    }
}

/// The calibrations of every robot: the store holds them, this serves their steps.
pub struct Calibrations {
    store: Store,
    sessions: Arc<BTreeMap<String, SessionHandle>>,
    /// Held through each step, so steps never interleave.
    turn: tokio::sync::Mutex<()>,
    /// Calibrations whose run a task is watching.
    watched: Mutex<HashSet<u64>>,
}

fn lock<T>(held: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    held.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Longest a run waits for the robot to be ready for it (standing still after the last run)
/// before it is refused with the reason.
const SETTLE: Duration = Duration::from_secs(2);

fn now_ms() -> u64 {
    unix_time().as_millis() as u64
}

/// Waits until `ready` gives a value for the robot's status; 504 naming `what` the robot did
/// not report if `limit` passes first.
async fn wait_status<T>(
    session: &SessionHandle,
    limit: Duration,
    what: &str,
    mut ready: impl FnMut(&RobotStatus) -> Option<T>,
) -> Result<T, ApiError> {
    let mut status = session.status_watch();
    let waited = async {
        loop {
            if let Some(value) = ready(&status.borrow_and_update()) {
                return Ok(value);
            }
            if status.changed().await.is_err() {
                return Err(ApiError::session_gone());
            }
        }
    };
    tokio::time::timeout(limit, waited).await.map_err(|_| {
        ApiError::new(
            StatusCode::GATEWAY_TIMEOUT,
            format!(
                "the robot did not report {what} within {} s",
                limit.as_secs()
            ),
        )
    })?
}

impl Calibrations {
    /// The calibrations kept in `store`, of the robots of `sessions`.
    pub fn new(store: Store, sessions: Arc<BTreeMap<String, SessionHandle>>) -> Arc<Self> {
        Arc::new(Self {
            store,
            sessions,
            turn: tokio::sync::Mutex::new(()),
            watched: Mutex::default(),
        })
    }

    fn not_found(id: u64) -> ApiError {
        ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no calibration with id {id}"),
        )
    }

    /// A calibration as stored; one stored while driving whose run nobody watches (the daemon
    /// restarted meanwhile) has that run marked to be driven again. Call with the turn held.
    async fn load(&self, id: u64) -> Result<Calibration, ApiError> {
        let mut calibration = self
            .store
            .calibration(id)
            .await?
            .ok_or_else(|| Self::not_found(id))?;
        if matches!(calibration.step, Step::Driving { .. }) && !lock(&self.watched).contains(&id) {
            calibration.on_unwatched();
            self.store.save_calibration(calibration.clone()).await?;
        }
        Ok(calibration)
    }

    /// A calibration, by id.
    pub async fn get(&self, id: u64) -> Result<Calibration, ApiError> {
        let _turn = self.turn.lock().await;
        self.load(id).await
    }

    /// The calibrations of `robot`, oldest first.
    pub async fn list(&self, robot: &str) -> Result<Vec<Calibration>, ApiError> {
        let _turn = self.turn.lock().await;
        let ids: Vec<u64> = self
            .store
            .calibrations(robot.to_string())
            .await?
            .iter()
            .map(|c| c.id)
            .collect();
        let mut all = Vec::with_capacity(ids.len());
        for id in ids {
            all.push(self.load(id).await?);
        }
        Ok(all)
    }

    /// Begins a calibration of the robot of `session`, from where it stands.
    pub async fn begin(
        &self,
        session: &SessionHandle,
        setup: Setup,
    ) -> Result<Calibration, ApiError> {
        let _turn = self.turn.lock().await;
        let status = session.status();
        let now = RobotView::of(&status);
        let previous = self
            .store
            .calibrations(session.name.clone())
            .await?
            .into_iter()
            .rev()
            .find_map(|c| match (c.step, c.result) {
                (Step::Applied { .. }, Some(result)) => Some(Previous {
                    id: c.id,
                    e_max_syst_mm: result.e_max_syst_mm,
                }),
                _ => None,
            });
        let calibration = Calibration::new(
            &session.name,
            setup,
            &now,
            geometry_of(&now.params),
            now_ms(),
            previous,
        )?;
        Ok(self.store.add_calibration(calibration).await?)
    }

    /// The session of the calibration's robot (404 if the daemon no longer has it).
    fn session_of(&self, calibration: &Calibration) -> Result<SessionHandle, ApiError> {
        self.sessions
            .get(&calibration.robot)
            .cloned()
            .ok_or_else(|| ApiError::unknown_robot(&calibration.robot))
    }

    /// Drives the calibration's next run: sets the robot's pose to the start mark, uploads the
    /// square and starts it; a task then watches for the run's end. Answers once the robot
    /// drives.
    pub async fn run(self: &Arc<Self>, id: u64) -> Result<Calibration, ApiError> {
        let _turn = self.turn.lock().await;
        let mut calibration = self.load(id).await?;
        let session = self.session_of(&calibration)?;
        // Right after a run the robot's status may still hold a sample taken while it drove:
        // give it a moment to report itself standing still before refusing.
        let _ = wait_status(&session, SETTLE, "a state a run can begin from", |status| {
            calibration.begin_run(&RobotView::of(status)).ok()
        })
        .await;
        let order = calibration.begin_run(&RobotView::of(&session.status()))?;
        let mission_id = drive(&session, &order).await?;
        calibration.on_started(mission_id);
        lock(&self.watched).insert(id);
        if let Err(error) = self.store.save_calibration(calibration.clone()).await {
            lock(&self.watched).remove(&id);
            return Err(error.into());
        }
        tokio::spawn(self.clone().watch(id, mission_id, session));
        Ok(calibration)
    }

    /// Waits for the end of the run driving `mission_id` and stores it.
    async fn watch(self: Arc<Self>, id: u64, mission_id: MissionId, session: SessionHandle) {
        let mut status = session.status_watch();
        let end = loop {
            let now = RobotView::of(&status.borrow_and_update());
            if let Some(end) = Calibration::run_end(mission_id, &now) {
                break Some(end);
            }
            if status.changed().await.is_err() {
                break None;
            }
        };
        let _turn = self.turn.lock().await;
        lock(&self.watched).remove(&id);
        let Some(end) = end else {
            return;
        };
        match self.store.calibration(id).await {
            Ok(Some(mut calibration)) if calibration.step == (Step::Driving { mission_id }) => {
                calibration.on_run_end(end);
                if let Err(error) = self.store.save_calibration(calibration).await {
                    tracing::warn!(id, %error, "cannot store the end of a calibration run");
                }
            }
            Ok(_) => {}
            Err(error) => tracing::warn!(id, %error, "cannot read a calibration at its run's end"),
        }
    }

    /// Takes the measured end point of the calibration's last run.
    pub async fn measure(&self, id: u64, point: Point) -> Result<Calibration, ApiError> {
        let _turn = self.turn.lock().await;
        let mut calibration = self.load(id).await?;
        calibration.measure(point)?;
        self.store.save_calibration(calibration.clone()).await?;
        Ok(calibration)
    }

    /// Sets the corrected geometry on the robot and waits until the robot reports it back.
    pub async fn apply(&self, id: u64) -> Result<Calibration, ApiError> {
        let _turn = self.turn.lock().await;
        let mut calibration = self.load(id).await?;
        let session = self.session_of(&calibration)?;
        let geometry = calibration.correction()?;
        let next = with_geometry(&session.status().params, geometry)?;
        send_command(&session, Command::SetParams(next)).await?;
        let what = "the corrected parameters it took back";
        wait_status(&session, REPORT_WAIT, what, |s| {
            (s.params == next).then_some(())
        })
        .await?;
        calibration.on_applied(now_ms());
        self.store.save_calibration(calibration.clone()).await?;
        Ok(calibration)
    }
}

/// Sets the start pose, uploads the square and starts it; the mission's id.
async fn drive(session: &SessionHandle, order: &RunOrder) -> Result<MissionId, ApiError> {
    let start = order.start;
    send_command(
        session,
        Command::SetPose(Pose {
            x: start.x as f32,
            y: start.y as f32,
            theta: start.theta as f32,
        }),
    )
    .await?;
    wait_status(session, REPORT_WAIT, "the start pose it was given", |s| {
        s.pose
            .filter(|p| (p.x - start.x).hypot(p.y - start.y) <= POSE_SET_MM)
            .map(|_| ())
    })
    .await?;
    let (reply, answer) = oneshot::channel();
    let request = Request::Upload {
        points: order.waypoints.clone(),
        from_robot: false,
        reply,
    };
    if !session.request(request).await {
        return Err(ApiError::session_gone());
    }
    let (mission_id, _) = answer.await.map_err(|_| ApiError::session_gone())??;
    wait_status(
        session,
        UPLOAD_WAIT,
        "the end of the square's upload",
        |s| {
            let upload = s.mission.upload.as_ref()?;
            (upload.mission_id == mission_id && upload.state != UploadState::Uploading)
                .then(|| (upload.state, upload.error.clone()))
        },
    )
    .await
    .and_then(|(state, error)| match state {
        UploadState::Completed => Ok(()),
        _ => Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "the square of run {} did not upload: {}",
                order.number,
                error.unwrap_or_default()
            ),
        )),
    })?;
    send_command(session, Command::Start).await?;
    Ok(mission_id)
}
