//! The ways a ground station reaches the emulated robot: a pseudo-terminal it opens like a
//! USB serial adapter, an existing serial device, or TCP.

use std::io;

use tokio::net::TcpListener;
use tokio_serial::{SerialPort, SerialPortBuilderExt, SerialStream};

use crate::link::RobotHandle;

/// The client side of a pseudo-terminal: clients open [`path`](Pty::path) like a USB serial
/// adapter. Holding it keeps the device usable while clients come and go.
pub struct Pty {
    _slave: SerialStream,
    path: String,
}

impl Pty {
    /// Creates a pseudo-terminal in raw mode; returns the master side, for the robot to
    /// serve, and the client side.
    pub fn open() -> io::Result<(SerialStream, Self)> {
        let (master, mut slave) = SerialStream::pair().map_err(io::Error::other)?;
        slave.set_exclusive(false).map_err(io::Error::other)?;
        let path = slave
            .name()
            .ok_or_else(|| io::Error::other("pseudo-terminal has no name"))?;
        Ok((
            master,
            Self {
                _slave: slave,
                path,
            },
        ))
    }

    /// Device path of the slave side (e.g. `/dev/pts/3`).
    pub fn path(&self) -> &str {
        &self.path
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
