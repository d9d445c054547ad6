//! The boot id: a count of boots kept in RAM that a reset does not clear (QEMU keeps RAM
//! across `system_reset`, and cortex-m-rt leaves `.uninit` alone), since QEMU's RNG is an
//! empty register block.

use core::mem::MaybeUninit;

/// Marks the count as written by an earlier boot.
const MAGIC: u32 = 0x5741_594C;

/// The magic word and the count, untouched by the start-up code.
#[unsafe(link_section = ".uninit.BOOT_COUNT")]
static mut BOOT_COUNT: MaybeUninit<[u32; 2]> = MaybeUninit::uninit();

/// This boot's id: one more than the last boot's, 1 at the first boot after power-up.
pub fn next() -> u32 {
    let slot = &raw mut BOOT_COUNT;
    // SAFETY: called once, at boot, before any interrupt is enabled, so nothing else reads or
    // writes the slot; every bit pattern is a valid `[u32; 2]`, and the read is volatile as
    // the memory comes from the previous boot.
    let [magic, count] = unsafe { slot.cast::<[u32; 2]>().read_volatile() };
    let id = if magic == MAGIC {
        count.wrapping_add(1)
    } else {
        1
    };
    // SAFETY: as above; the slot is valid, aligned memory of this type.
    unsafe { slot.cast::<[u32; 2]>().write_volatile([MAGIC, id]) };
    id
}
