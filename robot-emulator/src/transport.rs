//! The ways a ground station reaches the emulated robot: a pseudo-terminal it opens like a
//! USB serial adapter, an existing serial device, or TCP.

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::task::{Context, Poll, ready};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpListener;
use tokio::time::Sleep;
use tokio_serial::{SerialPort, SerialPortBuilderExt, SerialStream};

use crate::link::RobotHandle;

/// How often the master side looks again for a client while none has the device open.
const NO_CLIENT_POLL: Duration = Duration::from_millis(20);

/// The robot's side of a pseudo-terminal. Clients open [`path`](PtyMaster::path) like a USB
/// serial adapter and may close and reopen it: while no client has it open, reads wait and
/// writes are discarded, as bytes sent into an unplugged cable would be.
pub struct PtyMaster {
    master: SerialStream,
    path: String,
    retry: Option<Pin<Box<Sleep>>>,
}

fn no_client(error: &io::Error) -> bool {
    error.raw_os_error() == Some(libc::EIO)
}

impl PtyMaster {
    /// Creates a pseudo-terminal in raw mode, with no client attached.
    pub fn open() -> io::Result<Self> {
        let (master, slave) = SerialStream::pair().map_err(io::Error::other)?;
        let path = slave
            .name()
            .ok_or_else(|| io::Error::other("pseudo-terminal has no name"))?;
        drop(slave);
        Ok(Self {
            master,
            path,
            retry: None,
        })
    }

    /// Device path of the client side (e.g. `/dev/pts/3`).
    pub fn path(&self) -> &str {
        &self.path
    }
}

impl AsyncRead for PtyMaster {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        loop {
            if let Some(retry) = this.retry.as_mut() {
                ready!(retry.as_mut().poll(cx));
                this.retry = None;
            }
            match Pin::new(&mut this.master).poll_read(cx, buf) {
                Poll::Ready(Err(error)) if no_client(&error) => {
                    this.retry = Some(Box::pin(tokio::time::sleep(NO_CLIENT_POLL)));
                }
                other => return other,
            }
        }
    }
}

impl AsyncWrite for PtyMaster {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        match Pin::new(&mut self.get_mut().master).poll_write(cx, buf) {
            Poll::Ready(Err(error)) if no_client(&error) => Poll::Ready(Ok(buf.len())),
            other => other,
        }
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match Pin::new(&mut self.get_mut().master).poll_flush(cx) {
            Poll::Ready(Err(error)) if no_client(&error) => Poll::Ready(Ok(())),
            other => other,
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().master).poll_shutdown(cx)
    }
}

/// Opens a serial device at `baud`.
pub fn open_serial(path: &str, baud: u32) -> io::Result<SerialStream> {
    tokio_serial::new(path, baud)
        .open_native_async()
        .map_err(io::Error::other)
}

/// Accepts TCP clients on `listener` forever, each replacing the previous one.
pub async fn serve_tcp(listener: TcpListener, robot: RobotHandle) -> io::Result<()> {
    loop {
        let (stream, peer) = listener.accept().await?;
        stream.set_nodelay(true)?;
        tracing::info!(%peer, "TCP client");
        if !robot.connect(stream).await {
            return Ok(());
        }
    }
}
