//! API errors: a status code and a JSON body `{"error": "...", "detail": ...}`.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::Value;

use crate::session::core::Refusal;
use crate::store::StoreError;

/// An error answer.
#[derive(Debug)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// What went wrong, in one sentence.
    pub error: String,
    /// Structured details (which waypoint, which field), if any.
    pub detail: Value,
}

impl ApiError {
    /// An error with no details.
    pub fn new(status: StatusCode, error: impl Into<String>) -> Self {
        Self {
            status,
            error: error.into(),
            detail: Value::Null,
        }
    }

    /// Adds details.
    pub fn with_detail(mut self, detail: Value) -> Self {
        self.detail = detail;
        self
    }

    /// 404 for an unknown robot.
    pub fn unknown_robot(name: &str) -> Self {
        Self::new(StatusCode::NOT_FOUND, format!("no robot named `{name}`"))
    }

    /// 503 when a session has ended (daemon shutting down).
    pub fn session_gone() -> Self {
        Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "the robot's session has stopped",
        )
    }
}

impl From<Refusal> for ApiError {
    fn from(refusal: Refusal) -> Self {
        let status = match &refusal {
            Refusal::NotConnected(_) | Refusal::Busy(_) | Refusal::Unreachable { .. } => {
                StatusCode::SERVICE_UNAVAILABLE
            }
            Refusal::Conflict(_) | Refusal::TooFar { .. } => StatusCode::CONFLICT,
            Refusal::OverCapacity { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            Refusal::Unstorable(_) => StatusCode::INSUFFICIENT_STORAGE,
        };
        let detail = match &refusal {
            Refusal::OverCapacity { count, capacity } => {
                serde_json::json!({ "count": count, "capacity": capacity })
            }
            Refusal::TooFar {
                distance_mm,
                limit_mm,
            } => serde_json::json!({ "distance_mm": distance_mm, "limit_mm": limit_mm }),
            Refusal::Unreachable { failsafe_in_ms, .. } => {
                serde_json::json!({ "stop": "pending", "failsafe_in_ms": failsafe_in_ms })
            }
            _ => Value::Null,
        };
        Self::new(status, refusal.to_string()).with_detail(detail)
    }
}

impl From<crate::access::Denied> for ApiError {
    /// 400 for a missing or malformed `Host`, 421 for a foreign one, 403 for a foreign origin,
    /// 401 for a missing or wrong token.
    fn from(denied: crate::access::Denied) -> Self {
        let status = StatusCode::from_u16(denied.status()).unwrap_or(StatusCode::FORBIDDEN);
        Self::new(status, denied.to_string())
    }
}

impl From<StoreError> for ApiError {
    /// 507 when the disk is full, 503 when the store is stalled or closed, 500 otherwise; the
    /// message says what failed and names no path.
    fn from(error: StoreError) -> Self {
        let status = match &error {
            _ if error.is_disk_full() => StatusCode::INSUFFICIENT_STORAGE,
            StoreError::Busy | StoreError::Closed => StatusCode::SERVICE_UNAVAILABLE,
            _ => StatusCode::INTERNAL_SERVER_ERROR,
        };
        tracing::warn!(%error, "store request failed");
        Self::new(status, error.to_string())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (
            self.status,
            Json(serde_json::json!({ "error": self.error, "detail": self.detail })),
        )
            .into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn store_failures_map_to_their_status() {
        let full = rusqlite::Error::SqliteFailure(
            rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_FULL),
            None,
        );
        let cases = [
            (StoreError::Sqlite(full), StatusCode::INSUFFICIENT_STORAGE),
            (
                StoreError::Io {
                    what: "cannot write",
                    source: std::io::ErrorKind::StorageFull.into(),
                },
                StatusCode::INSUFFICIENT_STORAGE,
            ),
            (StoreError::Busy, StatusCode::SERVICE_UNAVAILABLE),
            (StoreError::Closed, StatusCode::SERVICE_UNAVAILABLE),
            (
                StoreError::Corrupt("run r1: bad".into()),
                StatusCode::INTERNAL_SERVER_ERROR,
            ),
        ];
        for (error, status) in cases {
            let text = error.to_string();
            let answer = ApiError::from(error);
            assert_eq!((answer.status, answer.error), (status, text));
        }
    }
}
