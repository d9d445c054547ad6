//! What the runner needs of a board's link to the ground station.

use waylink_firmware::LinkTx;

/// A board's serial link: the firmware's transmit side plus the bytes received since the
/// last call.
pub trait Link: LinkTx {
    /// Moves received bytes into `buf`, oldest first; returns how many (0 when none wait).
    fn receive(&mut self, buf: &mut [u8]) -> usize;

    /// Whether received bytes wait: the main loop sleeps only when none do. Called with
    /// interrupts masked, so that a byte arriving after it still wakes the sleep.
    fn pending(&self) -> bool;
}
