//! The browser app of `web/`, embedded in the binary at compile time, so `waylinkd` serves
//! it from any working directory.

use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use include_dir::{Dir, include_dir};

use super::error::ApiError;

static WEB: Dir<'static> = include_dir!("$CARGO_MANIFEST_DIR/../web");

fn content_type(path: &str) -> &'static str {
    match path.rsplit('.').next() {
        Some("html") => "text/html; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("js") => "text/javascript; charset=utf-8",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("json") => "application/json",
        _ => "application/octet-stream",
    }
}

fn file(path: &str) -> Response {
    match WEB.get_file(path) {
        Some(file) => (
            [
                (header::CONTENT_TYPE, content_type(path)),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            file.contents(),
        )
            .into_response(),
        None => {
            ApiError::new(StatusCode::NOT_FOUND, format!("no such file `/{path}`")).into_response()
        }
    }
}

/// `GET /`
pub async fn index() -> Response {
    file("index.html")
}

/// `GET /{*path}` for the app's files.
pub async fn asset(Path(path): Path<String>) -> Response {
    if path.starts_with("api/") {
        return ApiError::new(StatusCode::NOT_FOUND, "no such route (see docs/API.md)")
            .into_response();
    }
    file(&path)
}
