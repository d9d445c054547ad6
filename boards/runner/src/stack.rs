//! The stack's high-water mark, by painting: at boot every word between the end of the
//! statics and the stack pointer is filled with a pattern; the deepest word no longer
//! holding it tells how deep the stack has ever reached.

/// The paint: unlikely as data, and not a valid code or stack address.
const PAINT: u32 = 0xCCCC_CCCC;
/// Words left unpainted below the stack pointer [`paint`] reads, for its own frame.
const GUARD_WORDS: usize = 16;

unsafe extern "C" {
    /// The first byte after the statics (cortex-m-rt's linker script).
    static mut __sheap: u32;
    /// The top of the stack (cortex-m-rt's linker script).
    static _stack_start: u32;
}

/// Paints the free stack below the caller. Call it first thing in `main`, before
/// interrupts are enabled.
#[inline(never)]
pub fn paint() {
    let floor = &raw mut __sheap;
    // This function's own frame may be pushed below the stack pointer it reads: leave it room.
    let below = (cortex_m::register::msp::read() as *mut u32).wrapping_sub(GUARD_WORDS);
    let mut word = floor;
    while word < below {
        // SAFETY: `word` lies between the end of the statics and `GUARD_WORDS` words below
        // this function's stack pointer: memory no live value uses (this leaf function's
        // frame is in the guard, and no interrupt is enabled yet); written word by word,
        // aligned.
        unsafe { word.write_volatile(PAINT) };
        word = word.wrapping_add(1);
    }
}

/// The deepest the stack has reached since [`paint`], in bytes from its top.
pub fn high_water() -> usize {
    let floor = &raw const __sheap;
    let top = &raw const _stack_start as usize;
    let mut word = floor;
    while (word as usize) < top {
        // SAFETY: `word` lies between the end of the statics and the top of the stack, RAM
        // this program owns; it is read word by word, aligned, volatile since the stack may
        // have written it.
        if unsafe { word.read_volatile() } != PAINT {
            break;
        }
        word = word.wrapping_add(1);
    }
    top - word as usize
}
