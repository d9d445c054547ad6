//! The HTTP connection loop that serves the router (HTTP/1.1, WebSocket upgrades included):
//! at most `max_connections` at once, each with a header-read timeout (which also bounds the
//! keep-alive wait between requests), a body deadline ([`crate::body_deadline`]: a body that
//! trickles in) and an idle timeout (no byte read or written, a stalled body or a client that
//! stops reading its answer). Past the limit a new connection gets `503` and is closed; the
//! connections already open are not touched.

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::{Router, middleware};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, watch};
use tokio::time::{Instant, Sleep};

use crate::config::Settings;

/// Longest wait at shutdown for open HTTP connections to finish their requests.
const DRAIN: Duration = Duration::from_secs(5);
/// Refused connections being answered at once and given time to read their answer; past this
/// the answer is written without waiting and the connection closed.
const REFUSING: usize = 32;
/// Reads of 1 KiB a refusal written without waiting makes of what the client already sent,
/// so that closing does not reset the connection (bounded: a refusal never waits).
const REFUSE_DRAIN: usize = 64;
/// Time a refused connection has to take its `503`.
const REFUSE_TIME: Duration = Duration::from_secs(1);
/// Pause after a failed accept (out of file descriptors), so the loop does not spin.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// The connection limit and timeouts.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Connections served at once (WebSockets count until they close).
    pub max_connections: usize,
    /// Time to send a complete request head, from the connection or the previous answer.
    pub header_timeout: Duration,
    /// Time a connection may move no byte.
    pub idle_timeout: Duration,
    /// Time a request body has to arrive whole, from its head.
    pub body_timeout: Duration,
}

impl Limits {
    /// The limits of `settings`.
    pub fn of(settings: &Settings) -> Self {
        Self {
            max_connections: settings.max_connections,
            header_timeout: Duration::from_millis(settings.header_timeout_ms),
            idle_timeout: Duration::from_millis(settings.idle_timeout_ms),
            body_timeout: Duration::from_millis(settings.body_timeout_ms),
        }
    }
}

/// Serves `router` on `listener` until `shutdown` resolves; then stops accepting, lets open
/// requests finish (for up to 5 s) and returns.
pub async fn serve(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    shutdown: impl Future<Output = ()>,
) {
    let body_timeout = limits.body_timeout;
    let router = router.layer(middleware::from_fn(move |request, next| {
        crate::body_deadline::within(body_timeout, request, next)
    }));
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let refusing = Arc::new(Semaphore::new(REFUSING));
    let (stop, stopped) = watch::channel(false);
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout);
    tokio::pin!(shutdown);
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(error) => {
                    tracing::warn!(%error, "HTTP accept failed");
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            tracing::warn!(%peer, limit = limits.max_connections, "too many connections: refused");
            refuse(stream, limits.max_connections, &refusing);
            continue;
        };
        let io = TokioIo::new(Watched::new(stream, limits.idle_timeout, slot));
        let connection = http
            .serve_connection(io, TowerToHyperService::new(router.clone()))
            .with_upgrades();
        let mut stopped = stopped.clone();
        tokio::spawn(async move {
            tokio::pin!(connection);
            let stopping = async move {
                let _ = stopped.wait_for(|stop| *stop).await;
            };
            let result = tokio::select! {
                result = connection.as_mut() => result,
                () = stopping => {
                    connection.as_mut().graceful_shutdown();
                    connection.await
                }
            };
            if let Err(error) = result {
                tracing::debug!(%peer, %error, "HTTP connection ended");
            }
        });
    }
    drop(listener);
    stop.send_replace(true);
    let all = u32::try_from(limits.max_connections).unwrap_or(u32::MAX);
    if tokio::time::timeout(DRAIN, slots.acquire_many(all))
        .await
        .is_err()
    {
        tracing::warn!(
            "HTTP connections still open after {} s: closing them",
            DRAIN.as_secs()
        );
    }
}

/// Answers a connection past the limit with `503` and closes it, in a task of its own (at
/// most [`REFUSING`] at once, each for at most [`REFUSE_TIME`]); past that, at once: the
/// answer is written without waiting (a new socket's send buffer takes it whole), what the
/// client already sent is read, and the connection is closed.
fn refuse(mut stream: TcpStream, limit: usize, refusing: &Arc<Semaphore>) {
    let body = serde_json::json!({
        "error": format!("too many connections: {limit} at most; try again later")
    })
    .to_string();
    let answer = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\ncontent-length: {}\r\nretry-after: 1\r\nconnection: close\r\n\r\n{body}",
        body.len()
    );
    let Ok(permit) = refusing.clone().try_acquire_owned() else {
        if stream.try_write(answer.as_bytes()).is_ok() {
            let mut sink = [0u8; 1024];
            for _ in 0..REFUSE_DRAIN {
                if !matches!(stream.try_read(&mut sink), Ok(n) if n > 0) {
                    break;
                }
            }
        }
        return;
    };
    tokio::spawn(async move {
        let _permit = permit;
        let answered = async {
            stream.write_all(answer.as_bytes()).await?;
            stream.shutdown().await?;
            // Read what the client sent until it closes, so closing does not reset the
            // connection before the client has read the answer.
            let mut sink = [0u8; 1024];
            while stream.read(&mut sink).await? > 0 {}
            io::Result::Ok(())
        };
        let _ = tokio::time::timeout(REFUSE_TIME, answered).await;
    });
}

/// A connection's stream with its idle timer and its slot under the connection limit (freed
/// when the stream is dropped, after an upgrade too, and before the socket closes: fields drop
/// in order).
struct Watched {
    _slot: OwnedSemaphorePermit,
    stream: TcpStream,
    idle: Duration,
    deadline: Pin<Box<Sleep>>,
}

impl Watched {
    fn new(stream: TcpStream, idle: Duration, slot: OwnedSemaphorePermit) -> Self {
        Self {
            _slot: slot,
            stream,
            idle,
            deadline: Box::pin(tokio::time::sleep(idle)),
        }
    }

    fn moved(&mut self) {
        self.deadline.as_mut().reset(Instant::now() + self.idle);
    }

    /// What a pending read or write becomes: still pending, or an error once idle too long.
    fn pending<T>(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<T>> {
        match self.deadline.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                format!("no byte moved for {} ms", self.idle.as_millis()),
            ))),
            Poll::Pending => Poll::Pending,
        }
    }

    fn done<T>(
        &mut self,
        result: Poll<io::Result<T>>,
        moved: bool,
        cx: &mut Context<'_>,
    ) -> Poll<io::Result<T>> {
        match result {
            Poll::Ready(result) => {
                if moved {
                    self.moved();
                }
                Poll::Ready(result)
            }
            Poll::Pending => self.pending(cx),
        }
    }
}

impl AsyncRead for Watched {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        let result = Pin::new(&mut this.stream).poll_read(cx, buf);
        let moved = buf.filled().len() > before;
        this.done(result, moved, cx)
    }
}

impl AsyncWrite for Watched {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let result = Pin::new(&mut this.stream).poll_write(cx, buf);
        let moved = matches!(result, Poll::Ready(Ok(n)) if n > 0);
        this.done(result, moved, cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let result = Pin::new(&mut this.stream).poll_write_vectored(cx, bufs);
        let moved = matches!(result, Poll::Ready(Ok(n)) if n > 0);
        this.done(result, moved, cx)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }
}
