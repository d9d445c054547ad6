//! `POST /api/plan`: the PRM planner over HTTP.

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::http::{HeaderMap, StatusCode};

use super::error::ApiError;
use super::robots::{body, json_body};
use crate::plan::{Plan, PlanError, PlanRequest, plan};

/// Plans a path whose answer holds at most [`crate::plan::DEFAULT_MAX_WAYPOINTS`] (the emulated robot's
/// default capacity); 422 with the reason when there is none.
pub async fn post(
    headers: HeaderMap,
    raw: Result<Bytes, BytesRejection>,
) -> Result<Json<Plan>, ApiError> {
    let request: PlanRequest = json_body(&headers, &body(raw)?)?;
    let planned = tokio::task::spawn_blocking(move || plan(&request))
        .await
        .map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("planner failed: {e}"),
            )
        })?;
    planned.map(Json).map_err(|error| {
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
        };
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, error.to_string()).with_detail(detail)
    })
}
