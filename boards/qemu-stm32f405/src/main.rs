//! The Waylink robot on QEMU's STM32F405 machine (`qemu-system-arm -machine netduinoplus2`),
//! using only what QEMU 7.2 models of it: the USART and the timers, the Cortex-M4's SysTick
//! and NVIC. QEMU models the RCC, GPIO, DMA and RNG as empty register blocks, so this board
//! sets up no clock (QEMU's core runs at 168 MHz as it is), drives no motor (the robot's pose
//! is its dead reckoning, as in the emulator) and counts its boots for a boot id.
//!
//! Wiring: USART3 (QEMU's third `-serial`) is the link to the ground station, receiving by
//! interrupt into a ring; SysTick is the 1 kHz tick; with the `measure` feature, TIM2 counts
//! nanoseconds of virtual time (instructions under `-icount shift=0`) and USART1 (the first
//! `-serial`) carries the measurement report. scripts/qemu-robot.sh boots it.
#![no_std]
#![no_main]

mod boot_count;
mod usart;

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use stm32f4::stm32f405 as pac;
use waylink_board_runner::firmware::FirmwareConfig;

/// QEMU's core clock for this machine, Hz.
const CORE_HZ: u32 = 168_000_000;
/// The tick, Hz: `FirmwareConfig::default()`'s 1 ms.
const TICK_HZ: u32 = 1000;

#[entry]
fn main() -> ! {
    waylink_board_runner::stack::paint();
    let mut core = cortex_m::Peripherals::take().expect("taken once");
    let chip = pac::Peripherals::take().expect("taken once");
    let mut link = usart::Link::new(chip.USART3);
    #[cfg(feature = "measure")]
    measure::install(chip.TIM2, chip.USART1);
    waylink_board_runner::boot(FirmwareConfig::default(), &mut boot_count::next);

    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(CORE_HZ / TICK_HZ - 1);
    core.SYST.clear_current();
    core.SYST.enable_interrupt();
    core.SYST.enable_counter();
    link.listen();
    waylink_board_runner::run(&mut link)
}

#[exception]
fn SysTick() {
    waylink_board_runner::tick(&mut ());
}

#[cfg(feature = "measure")]
mod measure {
    //! The measurement probe: TIM2 as the clock, USART1 for the report.
    use super::pac;
    use waylink_board_runner::meter::{self, Probe};

    /// Starts TIM2 free-running over its 32 bits with no prescaler (QEMU clocks this
    /// machine's timers at 1 GHz of virtual time) and enables USART1's transmitter.
    pub fn install(tim2: pac::TIM2, usart1: pac::USART1) {
        tim2.psc().write(|w| w.psc().set(0));
        tim2.arr().write(|w| w.arr().set(u32::MAX));
        tim2.egr().write(|w| w.ug().set_bit());
        tim2.cr1().write(|w| w.cen().set_bit());
        usart1.cr1().write(|w| w.ue().set_bit().te().set_bit());
        meter::install(Probe { now, write });
    }

    fn now() -> u32 {
        // SAFETY: TIM2 was set up in `install` and is only read from here on; reading its
        // counter has no side effect.
        unsafe { (*pac::TIM2::ptr()).cnt().read().bits() }
    }

    fn write(text: &str) {
        // SAFETY: USART1 carries only this report, written from the main loop only.
        let usart1 = unsafe { &*pac::USART1::ptr() };
        for byte in text.bytes() {
            while usart1.sr().read().txe().bit_is_clear() {}
            usart1.dr().write(|w| w.dr().set(u16::from(byte)));
        }
    }
}
