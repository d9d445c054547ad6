//! Robot routes: status, mission upload, commands, parameters.

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};
use tokio::sync::oneshot;
use waylink_firmware::Point;
use waylink_firmware::params::{
    CONTROLLER_PARAMS, check_controller, controller_field, controller_field_mut, controller_index,
};
use waylink_firmware::path::{PathError, validate_path};
use waylink_host::paths::parse_csv;
use waylink_protocol::{Command, ControllerParams, Pose};

use super::AppState;
use super::error::ApiError;
use crate::session::outcome::{Ending, describe};
use crate::session::status::RobotStatus;
use crate::session::task::{Request, SessionHandle};

/// The session of robot `name`, or 404.
pub(crate) fn session<'a>(state: &'a AppState, name: &str) -> Result<&'a SessionHandle, ApiError> {
    state
        .sessions
        .get(name)
        .ok_or_else(|| ApiError::unknown_robot(name))
}

/// `GET /api/robots`
pub async fn list(State(state): State<AppState>) -> Json<Vec<RobotStatus>> {
    Json(state.sessions.values().map(|s| s.status()).collect())
}

/// `GET /api/robots/{name}`
pub async fn get(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<RobotStatus>, ApiError> {
    Ok(Json(session(&state, &name)?.status()))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MissionBody {
    waypoints: Vec<Point>,
}

/// The query of `PUT /api/robots/{name}/mission`.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MissionQuery {
    /// Where the mission begins.
    pub from: Option<MissionFrom>,
}

/// Where an uploaded mission begins.
#[derive(Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum MissionFrom {
    /// At the robot's position (`?from=robot`).
    Robot,
}

/// The request body, or the error for a rejected one (413 over the limit).
pub(crate) fn body(body: Result<Bytes, BytesRejection>) -> Result<Bytes, ApiError> {
    body.map_err(|rejection| {
        let status = rejection.status();
        let message = if status == StatusCode::PAYLOAD_TOO_LARGE {
            format!("request body larger than {} bytes", super::BODY_LIMIT)
        } else {
            rejection.body_text()
        };
        ApiError::new(status, message)
    })
}

fn media_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            v.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        })
        .unwrap_or_default()
}

/// Parses a JSON body, checking the content type (415) and the syntax (400).
pub(crate) fn json_body<T: serde::de::DeserializeOwned>(
    headers: &HeaderMap,
    bytes: &[u8],
) -> Result<T, ApiError> {
    let media = media_type(headers);
    if media != "application/json" {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!("expected Content-Type application/json, got `{media}`"),
        ));
    }
    serde_json::from_slice(bytes)
        .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, format!("malformed JSON: {e}")))
}

fn path_error(error: PathError) -> ApiError {
    let detail = json!({ "index": error.index(), "reason": error.to_string() });
    ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        format!("invalid waypoints: {error}"),
    )
    .with_detail(detail)
}

/// `PUT /api/robots/{name}/mission` with JSON `{"waypoints":[..]}` or `text/csv` (`x,y`);
/// `?from=robot` begins the mission at the robot's position.
pub async fn put_mission(
    State(state): State<AppState>,
    Path(name): Path<String>,
    query: Result<Query<MissionQuery>, QueryRejection>,
    headers: HeaderMap,
    raw: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let session = session(&state, &name)?;
    let Query(query) = query.map_err(|rejection| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("{} (the only one is `from=robot`)", rejection.body_text()),
        )
    })?;
    let from_robot = query.from == Some(MissionFrom::Robot);
    let bytes = body(raw)?;
    let points = match media_type(&headers).as_str() {
        "application/json" => json_body::<MissionBody>(&headers, &bytes)?.waypoints,
        "text/csv" => {
            let text = std::str::from_utf8(&bytes)
                .map_err(|_| ApiError::new(StatusCode::BAD_REQUEST, "CSV body is not UTF-8"))?;
            parse_csv(text).map_err(|e| {
                ApiError::new(StatusCode::BAD_REQUEST, format!("malformed CSV: {e}"))
            })?
        }
        other => {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                format!("expected Content-Type application/json or text/csv, got `{other}`"),
            ));
        }
    };
    validate_path(&points).map_err(path_error)?;
    let (reply, answer) = oneshot::channel();
    let request = Request::Upload {
        points,
        from_robot,
        reply,
    };
    if !session.request(request).await {
        return Err(ApiError::session_gone());
    }
    let (mission_id, count) = answer.await.map_err(|_| ApiError::session_gone())??;
    let body = json!({ "mission_id": mission_id, "waypoints": count, "status": format!("/api/robots/{name}") });
    Ok((StatusCode::ACCEPTED, Json(body)).into_response())
}

/// `GET /api/robots/{name}/mission`
pub async fn get_mission(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let session = session(&state, &name)?;
    let mission = session.mission();
    let status = session.status();
    Ok(Json(json!({
        "state": status.mission.state,
        "reason": status.mission.reason,
        "upload": status.mission.upload,
        "mission_id": mission.as_ref().map(|m| m.mission_id),
        "crc": mission.as_ref().map(|m| m.crc),
        "waypoints": mission.as_ref().map(|m| &m.waypoints),
        "start_added": mission.as_ref().map(|m| m.start_added),
    })))
}

async fn command(state: &AppState, name: &str, command: Command) -> Result<Json<Value>, ApiError> {
    send_command(session(state, name)?, command).await?;
    Ok(Json(json!({ "result": "done" })))
}

/// Sends `command` to the robot of `session` and waits until the robot has carried it out, or
/// answers the error for a refusal (409, 422), a timeout (504) or a session that cannot send it.
pub(crate) async fn send_command(
    session: &SessionHandle,
    command: Command,
) -> Result<(), ApiError> {
    let (reply, answer) = oneshot::channel();
    if !session.request(Request::Command { command, reply }).await {
        return Err(ApiError::session_gone());
    }
    let outcome = answer.await.map_err(|_| ApiError::session_gone())??;
    let (ending, detail) = describe(&command, outcome);
    let status = match ending {
        Ending::Done => return Ok(()),
        Ending::Refused => StatusCode::CONFLICT,
        Ending::OutOfRange => StatusCode::UNPROCESSABLE_ENTITY,
        Ending::TimedOut => StatusCode::GATEWAY_TIMEOUT,
    };
    Err(ApiError::new(status, detail.unwrap_or_default()))
}

/// `POST /api/robots/{name}/start`
pub async fn start(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    command(&state, &name, Command::Start).await
}

/// `POST /api/robots/{name}/stop`
pub async fn stop(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    command(&state, &name, Command::Stop).await
}

/// `POST /api/robots/{name}/pause`
pub async fn pause(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    command(&state, &name, Command::Pause).await
}

/// `POST /api/robots/{name}/resume`
pub async fn resume(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    command(&state, &name, Command::Resume).await
}

/// `GET /api/robots/{name}/true-pose`: where an emulated robot really is (its wheels' pose,
/// what a tape measure gives), for calibrating it without a tape; 404 for a robot that is not
/// emulated in this daemon.
pub async fn true_pose(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let pose = session(&state, &name)?.true_pose().ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            format!("robot `{name}` is not emulated in this daemon: its true pose is what a tape measure gives"),
        )
    })?;
    Ok(Json(
        json!({ "x": pose.x, "y": pose.y, "theta": pose.theta }),
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseBody {
    x: f64,
    y: f64,
    #[serde(default)]
    theta: f64,
}

/// `POST /api/robots/{name}/pose` with `{"x":..,"y":..,"theta":..}`
pub async fn set_pose(
    State(state): State<AppState>,
    Path(name): Path<String>,
    headers: HeaderMap,
    raw: Result<Bytes, BytesRejection>,
) -> Result<Json<Value>, ApiError> {
    session(&state, &name)?;
    let pose: PoseBody = json_body(&headers, &body(raw)?)?;
    let limit = waylink_firmware::path::MAX_COORDINATE_MM;
    let turn = std::f64::consts::TAU;
    if ![pose.x, pose.y, pose.theta].iter().all(|v| v.is_finite())
        || pose.x.abs() > limit
        || pose.y.abs() > limit
        || pose.theta.abs() > turn
    {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("pose must be finite, |x|, |y| ≤ {limit} mm and |theta| ≤ 2π ({turn:.4}) rad"),
        ));
    }
    let theta = waylink_firmware::control::wrap_angle(pose.theta);
    command(
        &state,
        &name,
        Command::SetPose(Pose {
            x: pose.x as f32,
            y: pose.y as f32,
            theta: theta as f32,
        }),
    )
    .await
}

/// `GET /api/robots/{name}/params`: the controller parameters as the robot last reported them
/// (in its hello, or after a change), with the parameter table; 503 before its first hello,
/// when the daemon does not know them.
pub async fn get_params(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let status = session(&state, &name)?.status();
    if status.robot.is_none() {
        let link = status.reason.as_deref().unwrap_or(status.link.as_str());
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "robot `{name}` has not said hello yet, so its parameters are not known ({link})"
            ),
        ));
    }
    Ok(Json(params_json(&status.params)))
}

/// An `f32` as the `f64` with the same shortest decimal form (0.0247, not 0.024700000882…).
fn tidy(value: f32) -> f64 {
    value.to_string().parse().unwrap_or(f64::from(value))
}

fn params_json(p: &ControllerParams) -> Value {
    let mut body = super::params::table_json();
    for (index, param) in CONTROLLER_PARAMS.iter().enumerate() {
        body[param.name] = json!(tidy(controller_field(p, index)));
    }
    body
}

/// `PUT /api/robots/{name}/params`: any subset of the controller parameters.
pub async fn put_params(
    State(state): State<AppState>,
    Path(name): Path<String>,
    headers: HeaderMap,
    raw: Result<Bytes, BytesRejection>,
) -> Result<Json<Value>, ApiError> {
    let current = session(&state, &name)?.status().params;
    let changes: serde_json::Map<String, Value> = json_body(&headers, &body(raw)?)?;
    let next = merged_params(&current, changes)?;
    command(&state, &name, Command::SetParams(next)).await
}

/// `changes` (parameter names and values) over `current`, checked against the table: 422 for
/// an unknown name, a value out of range or breaking an order, 400 for a value not a number.
pub(crate) fn merged_params(
    current: &ControllerParams,
    changes: serde_json::Map<String, Value>,
) -> Result<ControllerParams, ApiError> {
    let mut values = std::array::from_fn(|index| tidy(controller_field(current, index)));
    for (key, v) in changes {
        let index = controller_index(&key).ok_or_else(|| {
            let known: Vec<_> = CONTROLLER_PARAMS.iter().map(|p| p.name).collect();
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                format!("unknown parameter `{key}` (known: {})", known.join(", ")),
            )
        })?;
        values[index] = v.as_f64().ok_or_else(|| {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                format!("parameter `{key}` must be a number"),
            )
        })?;
    }
    check_controller(&values).map_err(|e| {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, e.to_string())
            .with_detail(json!({ "field": e.name, "value": e.value, "range": e.range.to_string() }))
    })?;
    let mut next = *current;
    for (index, value) in values.into_iter().enumerate() {
        *controller_field_mut(&mut next, index) = value as f32;
    }
    Ok(next)
}
