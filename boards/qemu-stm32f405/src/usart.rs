//! USART3 as the link: bytes received by its interrupt into a ring the main loop drains,
//! frames sent byte by byte (QEMU's USART sends at once, with no baud pacing).

use core::cell::RefCell;

use critical_section::Mutex;
use heapless::Deque;
use stm32f4::stm32f405::{self as pac, interrupt};
use waylink_board_runner::firmware::LinkTx;

/// Received bytes the main loop has not taken yet: 44 ms at 115200 baud.
static RECEIVED: Mutex<RefCell<Deque<u8, RING>>> = Mutex::new(RefCell::new(Deque::new()));

/// The ring's bytes.
const RING: usize = 512;

/// USART3, owned by the main loop (its receive interrupt reads only SR and DR).
pub struct Link {
    usart: pac::USART3,
}

impl Link {
    /// Enables USART3's receiver and transmitter (QEMU ignores the baud rate).
    pub fn new(usart: pac::USART3) -> Self {
        usart
            .cr1()
            .write(|w| w.ue().set_bit().te().set_bit().re().set_bit());
        Self { usart }
    }

    /// Enables the receive interrupt.
    pub fn listen(&mut self) {
        self.usart.cr1().modify(|_, w| w.rxneie().set_bit());
        // SAFETY: the interrupt's handler below shares only `RECEIVED`, behind a critical
        // section, so unmasking it cannot break a critical section.
        unsafe { cortex_m::peripheral::NVIC::unmask(pac::Interrupt::USART3) };
    }
}

impl LinkTx for Link {
    fn ready(&mut self) -> bool {
        self.usart.sr().read().txe().bit_is_set()
    }

    fn send(&mut self, frame: &[u8]) {
        for &byte in frame {
            while self.usart.sr().read().txe().bit_is_clear() {}
            self.usart.dr().write(|w| w.dr().set(u16::from(byte)));
        }
    }
}

impl waylink_board_runner::Link for Link {
    fn receive(&mut self, buf: &mut [u8]) -> usize {
        critical_section::with(|cs| {
            let mut received = RECEIVED.borrow_ref_mut(cs);
            let mut count = 0;
            for slot in buf.iter_mut() {
                let Some(byte) = received.pop_front() else {
                    break;
                };
                *slot = byte;
                count += 1;
            }
            count
        })
    }

    fn backlog(&self) -> bool {
        critical_section::with(|cs| RECEIVED.borrow_ref(cs).len() >= RING / 2)
    }
}

#[interrupt]
fn USART3() {
    // SAFETY: the handler reads only the status and data registers, which the main loop's
    // `Link` does not read (it writes DR's transmit side and reads SR's TXE only).
    let usart = unsafe { &*pac::USART3::ptr() };
    while usart.sr().read().rxne().bit_is_set() {
        let byte = usart.dr().read().dr().bits() as u8;
        // A full ring drops the byte: the protocol's CRC and retransmission recover it.
        critical_section::with(|cs| {
            let _ = RECEIVED.borrow_ref_mut(cs).push_back(byte);
        });
    }
}
