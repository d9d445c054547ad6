//! USART3, the link to the ESP32 radio, by DMA (docs/FIRMWARE.md, "An STM32F4 layout"):
//! DMA1 stream 1 (channel 4) receives into a ring in circular mode, with no interrupt per
//! byte, and the main loop reads how far it has written from the stream's remaining count;
//! DMA1 stream 3 (channel 4) sends one frame at a time from a buffer of its own. Both
//! buffers are statics in SRAM (the DMA does not reach the CCM).

use core::sync::atomic::{Ordering, compiler_fence};

use static_cell::ConstStaticCell;
use stm32f4xx_hal::ClearFlags;
use stm32f4xx_hal::dma::traits::{PeriAddress, Stream};
use stm32f4xx_hal::dma::{DmaChannel, DmaDataSize, DmaDirection, Stream1, Stream3};
use stm32f4xx_hal::pac::{DMA1, USART3};
use stm32f4xx_hal::serial::{Rx, Serial, Tx};
use waylink_board_runner::firmware::LinkTx;

/// The receive ring: 44 ms of traffic at 115200 baud.
const RING: usize = 512;
/// The largest frame the firmware sends.
const FRAME: usize = 256;

static RX_RING: ConstStaticCell<[u8; RING]> = ConstStaticCell::new([0; RING]);
static TX_BUFFER: ConstStaticCell<[u8; FRAME]> = ConstStaticCell::new([0; FRAME]);

/// USART3 with its two DMA streams.
pub struct Link {
    /// Kept so that nothing else can take USART3.
    _usart: (Tx<USART3>, Rx<USART3>),
    rx: Stream1<DMA1>,
    ring: *const u8,
    /// Where the next unread byte is in the ring.
    read: usize,
    tx: Stream3<DMA1>,
    buffer: &'static mut [u8; FRAME],
}

impl Link {
    /// Sets up both streams on `usart` (configured for DMA) and starts receiving.
    pub fn new(usart: Serial<USART3>, mut rx: Stream1<DMA1>, mut tx: Stream3<DMA1>) -> Self {
        let ring = RX_RING.take();
        let usart = usart.split();
        let data_register = usart.1.address();
        for (stream, direction) in [
            (
                &mut rx as &mut dyn StreamSetup,
                DmaDirection::PeripheralToMemory,
            ),
            (&mut tx, DmaDirection::MemoryToPeripheral),
        ] {
            stream.setup(data_register, direction);
        }
        rx.set_memory_address(ring.as_ptr() as u32);
        rx.set_number_of_transfers(RING as u16);
        rx.set_circular_mode(true);
        compiler_fence(Ordering::SeqCst);
        // SAFETY: the stream writes into `ring`, a static only this link reads (volatile,
        // through `ring`'s pointer), within its bounds (RING bytes, circular).
        unsafe { rx.enable() };
        Self {
            _usart: usart,
            rx,
            ring: ring.as_ptr(),
            read: 0,
            tx,
            buffer: TX_BUFFER.take(),
        }
    }

    /// How far the receive stream has written into the ring.
    fn written(&self) -> usize {
        (RING - usize::from(self.rx.number_of_transfers())) % RING
    }
}

/// The settings both streams share.
trait StreamSetup {
    fn setup(&mut self, data_register: u32, direction: DmaDirection);
}

impl<S: Stream + ClearFlags> StreamSetup for S {
    fn setup(&mut self, data_register: u32, direction: DmaDirection) {
        self.set_channel(DmaChannel::Channel4);
        self.set_peripheral_address(data_register);
        self.set_peripheral_increment(false);
        self.set_memory_increment(true);
        // SAFETY: the stream is disabled (just taken from the HAL, never enabled), as the
        // data sizes may only be set then; USART3's data register takes bytes.
        unsafe {
            self.set_memory_size(DmaDataSize::Byte);
            self.set_peripheral_size(DmaDataSize::Byte);
        }
        self.set_direction(direction);
        self.clear_all_flags();
    }
}

impl LinkTx for Link {
    fn ready(&mut self) -> bool {
        !self.tx.is_enabled()
    }

    fn send(&mut self, frame: &[u8]) {
        let len = frame.len().min(FRAME);
        self.buffer[..len].copy_from_slice(&frame[..len]);
        self.tx.clear_all_flags();
        self.tx.set_memory_address(self.buffer.as_ptr() as u32);
        self.tx.set_number_of_transfers(len as u16);
        compiler_fence(Ordering::SeqCst);
        // SAFETY: the stream reads `len` bytes of `buffer`, which is not written again until
        // the stream has finished (`ready` is false while it runs).
        unsafe { self.tx.enable() };
    }
}

impl waylink_board_runner::Link for Link {
    fn receive(&mut self, buf: &mut [u8]) -> usize {
        let written = self.written();
        let mut count = 0;
        while self.read != written && count < buf.len() {
            // SAFETY: `read` is below RING, so the byte is inside the ring; the read is
            // volatile because the DMA writes the ring behind the compiler's back, and the
            // byte has been written (it lies before the stream's position).
            buf[count] = unsafe { self.ring.add(self.read).read_volatile() };
            count += 1;
            self.read = (self.read + 1) % RING;
        }
        count
    }

    fn backlog(&self) -> bool {
        (self.written() + RING - self.read) % RING >= RING / 2
    }
}
