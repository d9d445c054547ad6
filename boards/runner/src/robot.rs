//! The firmware in its static, the tick and the main loop.

use core::cell::RefCell;
use core::sync::atomic::{AtomicBool, Ordering};

use critical_section::Mutex;
use static_cell::StaticCell;
use waylink_firmware::{BootIdSource, Firmware, FirmwareConfig, Steppers};
#[cfg(feature = "measure")]
use waylink_protocol::MissionState;

use crate::Link;

/// The mission capacity of every board image: two lists of 1024 waypoints, about 23 KB.
pub const CAPACITY: usize = 1024;

/// The firmware a board runs.
pub type Robot = Firmware<CAPACITY>;

/// The firmware's storage: zeroed `.bss` until [`boot`] builds the firmware there
/// (`Firmware::new_in`), so the image carries no copy of it in flash.
static STORAGE: StaticCell<Robot> = StaticCell::new();

/// The firmware, shared by the tick interrupt and the main loop; `None` until [`boot`].
static ROBOT: Mutex<RefCell<Option<&'static mut Robot>>> = Mutex::new(RefCell::new(None));

/// Set by every [`tick`], cleared by the main loop's pass that follows it.
static TICKED: AtomicBool = AtomicBool::new(false);

/// Boots the firmware: builds it into its static storage and shares it with [`tick`] and
/// [`run`]. Panics, so the robot stops at boot, if a parameter of `config` is out of its
/// range; a second call panics too (there is one firmware).
pub fn boot(config: FirmwareConfig, ids: &mut impl BootIdSource) {
    let robot = match Robot::new_in(STORAGE.uninit(), config, ids) {
        Ok(robot) => robot,
        Err(error) => panic!("a parameter is out of range: {error}"),
    };
    critical_section::with(|cs| *ROBOT.borrow_ref_mut(cs) = Some(robot));
}

/// Runs `call` on the firmware inside a critical section; nothing before [`boot`].
fn with<T>(call: impl FnOnce(&mut Robot) -> T) -> Option<T> {
    critical_section::with(|cs| ROBOT.borrow_ref_mut(cs).as_deref_mut().map(call))
}

/// One tick of the robot clock, from the board's 1 kHz timer interrupt.
pub fn tick(steppers: &mut impl Steppers) {
    #[cfg(feature = "measure")]
    {
        let started = crate::meter::start();
        let mut steppers = crate::meter::CountingSteppers::new(steppers);
        let ran = with(|robot| {
            let running = robot.state() == MissionState::Running;
            robot.tick(&mut steppers);
            (running, robot.params().ticks_per_period)
        });
        if let Some((running, ticks_per_period)) = ran {
            crate::meter::ticked(started, running, steppers.stepped(), ticks_per_period);
        }
    }
    #[cfg(not(feature = "measure"))]
    with(|robot| robot.tick(steppers));
    TICKED.store(true, Ordering::Relaxed);
}

/// The main loop, forever: a pass after every tick (sooner if the link's received bytes
/// cannot wait, [`Link::backlog`]) hands what arrived to the firmware in slices of at most
/// one frame, polls its timers once per millisecond of robot time, and transmits what it
/// queued. Between passes the core sleeps; an interrupt that neither ticked nor filled the
/// link's buffer (a received byte) sends it back to sleep, so the bytes of a millisecond are
/// taken in one pass, as a DMA ring gives them, not one pass each.
pub fn run(link: &mut impl Link) -> ! {
    let mut buf = [0u8; 256];
    let mut polled = None;
    loop {
        // Checked with interrupts masked, so that one arriving after the check still ends
        // the sleep; it runs once they are unmasked, and the loop checks again.
        while !cortex_m::interrupt::free(|_| {
            let due = TICKED.swap(false, Ordering::Relaxed) || link.backlog();
            if !due {
                cortex_m::asm::wfi();
            }
            due
        }) {}
        #[cfg(feature = "measure")]
        let started = crate::meter::start();
        loop {
            let received = link.receive(&mut buf);
            if received == 0 {
                break;
            }
            with(|robot| robot.receive(robot.robot_ms(), &buf[..received]));
            // Fewer than a slice: the link had no more (a byte arriving since keeps the next
            // pass from sleeping).
            if received < buf.len() {
                break;
            }
        }
        with(|robot| {
            let now = robot.robot_ms();
            if polled != Some(now) {
                polled = Some(now);
                robot.poll(now);
            }
        });
        with(|robot| robot.transmit(link));
        #[cfg(feature = "measure")]
        crate::meter::passed(started);
    }
}
