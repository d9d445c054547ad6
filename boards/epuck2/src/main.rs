//! The Waylink robot on the e-puck2's main processor, an STM32F407, through stm32f4xx-hal.
//! Read as a wiring diagram:
//!
//! - clocks: the 24 MHz crystal through the PLL to 168 MHz (APB1 42 MHz, APB2 84 MHz, 48 MHz
//!   for the RNG);
//! - motors: the bridge inputs of both steppers on port E, PE8 to PE15 ([`motors`]);
//! - tick: TIM7's update interrupt at 1 kHz calls the runner's tick;
//! - link: USART3 at 115200 baud on PD8 (TX) and PD9 (RX), to the ESP32 radio, receiving by
//!   circular DMA and sending by DMA ([`link`]);
//! - boot id: a word of the hardware random number generator.
//!
//! Everything else is the shared runner (waylink-board-runner) and the firmware.
#![no_std]
#![no_main]

mod link;
mod motors;

use core::cell::RefCell;

use cortex_m_rt::entry;
use critical_section::Mutex;
use stm32f4xx_hal::dma::StreamsTuple;
use stm32f4xx_hal::gpio::{Output, PartiallyErasedPin, Pin};
use stm32f4xx_hal::hal_02::blocking::rng::Read;
use stm32f4xx_hal::pac::{self, TIM7, interrupt};
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config;
use stm32f4xx_hal::serial::{self, Serial};
use stm32f4xx_hal::timer::{CounterHz, Event, Flag};
use waylink_board_runner::firmware::FirmwareConfig;

use crate::motors::Motors;

/// What the tick interrupt owns: its timer and the motors.
type Tick = (CounterHz<TIM7>, Motors);

/// The tick interrupt's timer and motors, here until its handler takes them.
static TICK: Mutex<RefCell<Option<Tick>>> = Mutex::new(RefCell::new(None));

#[entry]
fn main() -> ! {
    waylink_board_runner::stack::paint();
    let chip = pac::Peripherals::take().expect("taken once");
    let mut rcc = chip.RCC.freeze(
        Config::hse(24.MHz())
            .sysclk(168.MHz())
            .pclk1(42.MHz())
            .pclk2(84.MHz())
            .require_pll48clk(),
    );
    let gpiod = chip.GPIOD.split(&mut rcc);
    let gpioe = chip.GPIOE.split(&mut rcc);
    // Each motor's inputs in the order IN1, IN2, IN3, IN4.
    let motors = Motors::new(
        [
            output(gpioe.pe9),
            output(gpioe.pe8),
            output(gpioe.pe11),
            output(gpioe.pe10),
        ],
        [
            output(gpioe.pe13),
            output(gpioe.pe12),
            output(gpioe.pe14),
            output(gpioe.pe15),
        ],
    );

    let mut rng = chip.RNG.constrain(&mut rcc);
    // The RNG recovers from a seed error by itself; a clock error would repeat forever, but
    // the clock tree above gives it its 48 MHz.
    let mut boot_id = || loop {
        let mut word = [0; 4];
        if rng.read(&mut word).is_ok() {
            break u32::from_le_bytes(word);
        }
    };
    waylink_board_runner::boot(FirmwareConfig::default(), &mut boot_id);

    let dma1 = StreamsTuple::new(chip.DMA1, &mut rcc);
    let usart3 = Serial::new(
        chip.USART3,
        (gpiod.pd8, gpiod.pd9),
        serial::Config::default()
            .baudrate(115_200.bps())
            .dma(serial::config::DmaConfig::TxRx),
        &mut rcc,
    )
    .expect("115200 baud is in USART3's range");
    let mut link = link::Link::new(usart3, dma1.1, dma1.3);

    let mut timer = chip.TIM7.counter_hz(&mut rcc);
    timer.start(1.kHz()).expect("1 kHz is in TIM7's range");
    timer.listen(Event::Update);
    critical_section::with(|cs| *TICK.borrow_ref_mut(cs) = Some((timer, motors)));
    // SAFETY: the handler shares nothing with the main loop but `TICK` and the runner's
    // firmware, both behind critical sections, so unmasking it cannot break one.
    unsafe { cortex_m::peripheral::NVIC::unmask(pac::Interrupt::TIM7) };
    waylink_board_runner::run(&mut link)
}

/// A port E pin as a push-pull output, low.
fn output<const N: u8>(pin: Pin<'E', N>) -> PartiallyErasedPin<'E', Output> {
    pin.into_push_pull_output().erase_number()
}

#[interrupt]
fn TIM7() {
    static mut OWNED: Option<Tick> = None;
    let (timer, motors) = OWNED.get_or_insert_with(|| {
        critical_section::with(|cs| TICK.borrow_ref_mut(cs).take())
            .expect("main fills TICK before unmasking TIM7")
    });
    // Cleared first: cleared at the very end it can still read as set on return.
    timer.clear_flags(Flag::Update);
    waylink_board_runner::tick(motors);
}
