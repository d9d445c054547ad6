//! The board-independent part of a Waylink robot image, shared by every board crate: a board
//! sets up its clocks, pins and drivers, then hands them to this runner, which does the rest
//! as docs/FIRMWARE.md lays out:
//!
//! ```text
//! board main ─▶ boot(config, ids)   the firmware built into a static (nothing of it in .data)
//! timer interrupt (1 kHz) ─▶ tick(steppers) ─▶ Firmware::tick
//! board main ─▶ run(link) ─▶ loop { sleep until a tick (or a half-full receive buffer),
//!                                   Firmware::receive, Firmware::poll (once per ms),
//!                                   Firmware::transmit ─▶ Link }
//! ```
//!
//! The firmware is shared between the tick interrupt and the main loop through a critical
//! section, one firmware call per section, so a board must receive by DMA or by an
//! interrupt whose model tolerates the masking (docs/FIRMWARE.md, "Sharing the firmware").
//! With the `measure` feature, [`meter`] counts the cost of every call on a board clock and
//! reports it at the end of each run.
#![no_std]

pub mod link;
#[cfg(feature = "measure")]
pub mod meter;
pub mod robot;
pub mod stack;

pub use link::Link;
pub use robot::{CAPACITY, Robot, boot, run, tick};
pub use waylink_firmware as firmware;

/// A panic (a parameter out of range at boot, a broken invariant) stops the robot where it
/// stands: interrupts off, so no further tick steps a motor, and the core waits for a reset.
#[panic_handler]
fn panic(_info: &core::panic::PanicInfo) -> ! {
    cortex_m::interrupt::disable();
    loop {
        cortex_m::asm::wfi();
    }
}
