//! Odometry calibration routes (UMBmark): begin one from where the robot stands, drive each
//! run, enter each measured end point, apply the correction; every calibration is kept in the
//! history with its measurements and result.

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};
use waylink_firmware::Point;
use waylink_host::umbmark::{self, Direction};

use super::AppState;
use super::error::ApiError;
use super::robots::{body, json_body, session};
use crate::calibration::{Calibration, Setup, Step};

/// A calibration as the API shows it: as stored, with the runs in all, what comes next, both
/// squares' waypoints (for a drawing) and, after a calibration applied before it, the figure
/// before and after that correction.
fn view(c: &Calibration) -> Value {
    let mut value = json!(c);
    let next = c.runs.len();
    value["total_runs"] = json!(c.total_runs());
    value["next"] = match c.step {
        Step::AwaitingRun => {
            json!({ "action": "run", "run": next + 1, "direction": c.direction_of(next) })
        }
        Step::AwaitingMeasurement => json!({
            "action": "measure", "run": next, "direction": c.direction_of(next - 1),
            "believed": c.runs[next - 1].believed,
        }),
        Step::Driving { .. } => {
            json!({ "action": "wait", "run": next + 1, "direction": c.direction_of(next) })
        }
        Step::Complete => json!({ "action": "apply" }),
        Step::Applied { .. } => Value::Null,
    };
    let square = |d| umbmark::square(c.start, c.side_mm, d);
    value["squares"] = json!({ "cw": square(Direction::Cw), "ccw": square(Direction::Ccw) });
    value["comparison"] = match (c.previous, &c.result) {
        (Some(previous), Some(result)) => json!({
            "previous": previous.id,
            "before_mm": previous.e_max_syst_mm,
            "after_mm": result.e_max_syst_mm,
        }),
        _ => Value::Null,
    };
    value
}

/// `POST /api/robots/{name}/calibrations` with `{"arena": {"width", "height"}, "side_mm"?,
/// "runs"?}`: 201 with the new calibration.
pub async fn begin(
    State(state): State<AppState>,
    Path(name): Path<String>,
    headers: HeaderMap,
    raw: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let session = session(&state, &name)?;
    let setup: Setup = json_body(&headers, &body(raw)?)?;
    let calibration = state.calibrations.begin(session, setup).await?;
    Ok((StatusCode::CREATED, Json(view(&calibration))).into_response())
}

/// `GET /api/robots/{name}/calibrations`: oldest first.
pub async fn of_robot(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    session(&state, &name)?;
    let all = state.calibrations.list(&name).await?;
    Ok(Json(Value::Array(all.iter().map(view).collect())))
}

/// `GET /api/calibrations/{id}`
pub async fn get(
    State(state): State<AppState>,
    Path(id): Path<u64>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(view(&state.calibrations.get(id).await?)))
}

/// `POST /api/calibrations/{id}/run`: 202 once the robot drives the next run.
pub async fn run(State(state): State<AppState>, Path(id): Path<u64>) -> Result<Response, ApiError> {
    let calibration = state.calibrations.run(id).await?;
    Ok((StatusCode::ACCEPTED, Json(view(&calibration))).into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Measured {
    x: f64,
    y: f64,
}

/// `POST /api/calibrations/{id}/measurement` with `{"x", "y"}` (mm, the arena's frame).
pub async fn measure(
    State(state): State<AppState>,
    Path(id): Path<u64>,
    headers: HeaderMap,
    raw: Result<Bytes, BytesRejection>,
) -> Result<Json<Value>, ApiError> {
    let Measured { x, y } = json_body(&headers, &body(raw)?)?;
    let calibration = state.calibrations.measure(id, Point { x, y }).await?;
    Ok(Json(view(&calibration)))
}

/// `POST /api/calibrations/{id}/apply`: sets the corrected geometry on the robot.
pub async fn apply(
    State(state): State<AppState>,
    Path(id): Path<u64>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(view(&state.calibrations.apply(id).await?)))
}
