//! `POST /api/plan`: the PRM planner over HTTP.

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderMap, StatusCode};
use serde_json::{Value, json};

use super::AppState;
use super::error::ApiError;
use super::robots::{body, json_body, session};
use crate::plan::{
    DEFAULT_MAX_WAYPOINTS, PLAN_TIME, Plan, PlanError, PlanRequest, Stop, plan_within,
};

/// Plans a path whose answer holds at most [`crate::plan::DEFAULT_MAX_WAYPOINTS`] (the emulated
/// robot's default capacity); 422 with the reason when there is none. A request naming a robot
/// (`"robot": "emu"`) without a `start` starts at that robot's position. The plan runs on a
/// blocking thread within [`PLAN_TIME`], and is cancelled when this handler is dropped (its
/// client went away).
pub async fn post(
    State(state): State<AppState>,
    headers: HeaderMap,
    raw: Result<Bytes, BytesRejection>,
) -> Result<Json<Plan>, ApiError> {
    let mut request: Value = json_body(&headers, &body(raw)?)?;
    if let Some(fields) = request.as_object_mut()
        && let Some(robot) = fields.remove("robot")
    {
        let name = robot.as_str().ok_or_else(|| {
            ApiError::new(StatusCode::BAD_REQUEST, "`robot` must be a robot's name")
        })?;
        let pose = session(&state, name)?.status().pose;
        if !fields.contains_key("start") {
            let pose = pose
                .filter(|pose| pose.x.is_finite() && pose.y.is_finite())
                .ok_or_else(|| {
                    ApiError::new(
                        StatusCode::CONFLICT,
                        format!(
                            "robot `{name}` has not reported a finite pose yet; give a `start`"
                        ),
                    )
                })?;
            fields.insert("start".into(), json!({ "x": pose.x, "y": pose.y }));
        }
    }
    let request: PlanRequest = serde_json::from_value(request)
        .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, format!("malformed JSON: {e}")))?;
    let stop = Stop::after(PLAN_TIME);
    let _cancel = stop.cancel_on_drop();
    let planned =
        tokio::task::spawn_blocking(move || plan_within(&request, DEFAULT_MAX_WAYPOINTS, &stop))
            .await
            .map_err(|e| {
                ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    format!("planner failed: {e}"),
                )
            })?;
    planned.map(Json).map_err(|error| {
        let status = match error {
            PlanError::TimedOut { .. } | PlanError::Cancelled => StatusCode::SERVICE_UNAVAILABLE,
            _ => StatusCode::UNPROCESSABLE_ENTITY,
        };
        let detail = match error {
            PlanError::Invalid(_) => serde_json::json!({ "kind": "invalid" }),
            PlanError::Blocked { .. } => serde_json::json!({ "kind": "blocked" }),
            PlanError::NoPath { .. } => serde_json::json!({ "kind": "no_path" }),
            PlanError::TooManyWaypoints {
                needed,
                limit,
                min_spacing,
                ..
            } => serde_json::json!({
                "kind": "too_many_waypoints",
                "needed": needed,
                "limit": limit,
                "min_spacing": min_spacing,
            }),
            PlanError::TooCostly { estimate, limit } => serde_json::json!({
                "kind": "too_costly",
                "estimate": estimate,
                "limit": limit,
            }),
            PlanError::TimedOut { seconds } => serde_json::json!({
                "kind": "timed_out",
                "seconds": seconds,
            }),
            PlanError::Cancelled => serde_json::json!({ "kind": "cancelled" }),
        };
        ApiError::new(status, error.to_string()).with_detail(detail)
    })
}
