//! Run history routes: the reports of finished runs, their deletion and their recordings.
//! Every read of the history goes through the store's writer, so a run announced by a `run`
//! event is there; a recording is streamed from its file, and its samples read from it, on
//! tokio's blocking pool.

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};
use tokio_util::io::ReaderStream;

use super::AppState;
use super::error::ApiError;
use super::robots::session;
use crate::recording::{Samples, read_samples};
use crate::store::db::StoredRun;

/// The list form of a run: its summary, or the readable columns of a damaged row.
fn listed(run: &StoredRun) -> Value {
    match run {
        StoredRun::Report(report) => json!(report.summary()),
        StoredRun::Damaged(damaged) => json!(damaged),
        StoredRun::Unsaved { report, reason } => not_saved(json!(report.summary()), reason),
    }
}

/// `value` marked as not saved yet, with the reason.
fn not_saved(mut value: Value, reason: &str) -> Value {
    value["saved"] = json!(false);
    value["not_saved"] = json!(reason);
    value
}

fn summaries(runs: &[StoredRun]) -> Json<Value> {
    Json(Value::Array(runs.iter().map(listed).collect()))
}

fn no_run(id: &str) -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, format!("no run with id `{id}`"))
}

/// `GET /api/robots/{name}/runs`
pub async fn of_robot(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, ApiError> {
    session(&state, &name)?;
    Ok(summaries(&state.store.runs(Some(name)).await?))
}

/// `GET /api/runs`
pub async fn all(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    Ok(summaries(&state.store.runs(None).await?))
}

/// `GET /api/runs/{id}`: the report, or for a damaged row its readable columns and `damaged`.
pub async fn get(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    match state.store.run(id.clone()).await? {
        Some(StoredRun::Report(report)) => Ok(Json(json!(report))),
        Some(StoredRun::Damaged(damaged)) => Ok(Json(json!(damaged))),
        Some(StoredRun::Unsaved { report, reason }) => Ok(Json(not_saved(json!(report), &reason))),
        None => Err(no_run(&id)),
    }
}

/// `DELETE /api/runs/{id}`
pub async fn delete(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    if state.store.delete_run(id.clone()).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(no_run(&id))
    }
}

/// The file name of run `id`'s recording, or 404.
async fn recording_file(state: &AppState, id: &str) -> Result<String, ApiError> {
    let run = state
        .store
        .run(id.to_string())
        .await?
        .ok_or_else(|| no_run(id))?;
    run.report()
        .and_then(|r| r.recording.clone())
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                format!("run `{id}` has no recording"),
            )
        })
}

/// `GET /api/runs/{id}/samples`: the run's telemetry samples from its recording, read on
/// tokio's blocking pool.
pub async fn samples(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Samples>, ApiError> {
    let file = recording_file(&state, &id).await?;
    let path = state.store.recordings_dir().join(&file);
    if !path.exists() {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("recording of run `{id}` is missing"),
        ));
    }
    let read = tokio::task::spawn_blocking(move || read_samples(&path)).await;
    match read {
        Ok(Ok(samples)) => Ok(Json(samples)),
        Ok(Err(error)) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            error.to_string(),
        )),
        Err(error) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("reading the recording of run `{id}` failed: {error}"),
        )),
    }
}

/// `GET /api/runs/{id}/recording.mcap`
pub async fn recording(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let file = recording_file(&state, &id).await?;
    let opened = tokio::fs::File::open(state.store.recordings_dir().join(&file))
        .await
        .map_err(|e| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                format!("recording of run `{id}` is missing: {}", e.kind()),
            )
        })?;
    let disposition = format!("attachment; filename=\"{file}\"");
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        Body::from_stream(ReaderStream::new(opened)),
    )
        .into_response())
}
