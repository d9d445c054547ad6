//! What the runner needs of a board's link to the ground station.

use waylink_firmware::LinkTx;

/// A board's serial link: the firmware's transmit side plus the bytes received since the
/// last call.
pub trait Link: LinkTx {
    /// Moves received bytes into `buf`, oldest first; returns how many (0 when none wait).
    fn receive(&mut self, buf: &mut [u8]) -> usize;

    /// Whether so many received bytes wait that they should be taken before the next tick
    /// (the main loop otherwise takes them once per tick): a receive buffer at least half
    /// full. Called with interrupts masked, so that a byte arriving after it still wakes
    /// the sleep.
    fn backlog(&self) -> bool;
}
