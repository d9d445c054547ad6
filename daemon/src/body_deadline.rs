//! The deadline of a request's body: it must arrive whole within the body timeout of its head,
//! however it trickles in. Past the deadline the request is answered `408` and its connection
//! closed; a handler that never reads the body does not wait for it (the connection stops
//! reading and closes after the answer).
//!
//! With the header timeout (the head, counted from the connection or the previous answer),
//! this bounds the time any request holds a connection before it is answered.

use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::{Body, Bytes, HttpBody};
use axum::extract::Request;
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use http_body::{Frame, SizeHint};
use tokio::time::Sleep;

use crate::api::error::ApiError;

/// The body of a request did not arrive within its deadline.
#[derive(Debug, thiserror::Error)]
#[error("the request body did not arrive within {} ms (body_timeout_ms)", .0.as_millis())]
pub struct BodyTimedOut(pub Duration);

/// The middleware: gives the body of `request` (if it has one) `timeout` from now.
pub async fn within(timeout: Duration, request: Request, next: Next) -> Response {
    if request.body().is_end_stream() {
        return next.run(request).await;
    }
    let expired = Arc::new(AtomicBool::new(false));
    let timed = {
        let expired = expired.clone();
        request.map(|body| {
            Body::new(Timed {
                body,
                deadline: Box::pin(tokio::time::sleep(timeout)),
                timeout,
                expired,
            })
        })
    };
    let response = next.run(timed).await;
    if !expired.load(Ordering::Acquire) {
        return response;
    }
    tracing::debug!(timeout_ms = timeout.as_millis(), "request body timed out");
    let mut answer = ApiError::new(
        StatusCode::REQUEST_TIMEOUT,
        BodyTimedOut(timeout).to_string(),
    )
    .into_response();
    answer
        .headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    answer
}

/// A body that fails once its deadline has passed.
struct Timed {
    body: Body,
    deadline: Pin<Box<Sleep>>,
    timeout: Duration,
    expired: Arc<AtomicBool>,
}

impl HttpBody for Timed {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        if let Poll::Ready(frame) = Pin::new(&mut self.body).poll_frame(cx) {
            return Poll::Ready(frame);
        }
        if self.deadline.as_mut().poll(cx).is_pending() {
            return Poll::Pending;
        }
        self.expired.store(true, Ordering::Release);
        Poll::Ready(Some(Err(axum::Error::new(BodyTimedOut(self.timeout)))))
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.body.size_hint()
    }
}
