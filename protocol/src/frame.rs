//! Framing: how a message becomes bytes on the wire, and back.
//!
//! ```text
//! raw frame   = version:u8 | seq:u8 | postcard body | crc16 (little-endian)
//! wire frame  = COBS(raw frame) | 0x00
//! ```
//!
//! The CRC is CRC-16/IBM-SDLC over version, seq and body. [`FrameEncoder`] builds wire frames
//! into a caller's buffer; [`FrameDecoder`] takes bytes in any slicing and hands out complete,
//! verified frames, resynchronising on the next delimiter after any error.

use core::marker::PhantomData;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::{MAX_FRAME_LEN, PROTOCOL_VERSION};

/// Bytes of the raw frame that are not body: version, sequence number, CRC.
pub const FRAME_HEADER_LEN: usize = 2;
/// Length of the CRC trailer.
pub const FRAME_CRC_LEN: usize = 2;
/// Largest raw frame (before COBS) that fits [`MAX_FRAME_LEN`] on the wire.
pub const MAX_RAW_LEN: usize = MAX_FRAME_LEN - 2;
/// Largest postcard body a frame can carry.
pub const MAX_BODY_LEN: usize = MAX_RAW_LEN - FRAME_HEADER_LEN - FRAME_CRC_LEN;

const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_SDLC);

/// CRC-16/IBM-SDLC of `bytes`, as used in the frame trailer.
pub fn frame_crc(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The message body is longer than [`MAX_BODY_LEN`].
    #[error("message body does not fit in a frame ({max} bytes at most)", max = MAX_BODY_LEN)]
    TooLong,
}

/// Why received bytes did not make a frame. Each kind is counted in [`LinkCounters`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The bytes between two delimiters are not valid COBS.
    #[error("invalid COBS encoding")]
    Cobs,
    /// The frame is shorter than header plus CRC.
    #[error("frame too short ({len} bytes)")]
    TooShort {
        /// Raw length after COBS decoding.
        len: usize,
    },
    /// More than [`MAX_FRAME_LEN`] bytes arrived without a delimiter; they were discarded.
    #[error("frame longer than {max} bytes discarded", max = MAX_FRAME_LEN)]
    Oversize,
    /// The CRC trailer does not match the content.
    #[error("CRC mismatch (frame says {received:#06x}, content gives {computed:#06x})")]
    Crc {
        /// CRC carried by the frame.
        received: u16,
        /// CRC computed over the received content.
        computed: u16,
    },
    /// The frame is intact but written in another protocol version.
    #[error("protocol version {received} (this end speaks {expected})")]
    Version {
        /// Version in the frame header.
        received: u8,
        /// Version this decoder accepts.
        expected: u8,
    },
    /// The frame is intact but its body is not a valid message.
    #[error("undecodable message body")]
    Body,
}

/// A verified frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame<M> {
    /// Sender's sequence number (wraps at 256).
    pub seq: u8,
    /// The message.
    pub message: M,
}

/// Builds wire frames and numbers them.
#[derive(Clone)]
pub struct FrameEncoder {
    version: u8,
    next_seq: u8,
    /// Where each raw frame is built before COBS: kept, so that no frame begins by clearing
    /// 254 bytes (about 120 instructions on a Cortex-M4).
    raw: [u8; MAX_RAW_LEN],
}

impl core::fmt::Debug for FrameEncoder {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FrameEncoder")
            .field("version", &self.version)
            .field("next_seq", &self.next_seq)
            .finish_non_exhaustive()
    }
}

impl Default for FrameEncoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameEncoder {
    /// An encoder for [`PROTOCOL_VERSION`], starting at sequence number 0.
    pub fn new() -> Self {
        Self::with_version(PROTOCOL_VERSION)
    }

    /// An encoder that writes another protocol version in its headers (for testing peers).
    pub fn with_version(version: u8) -> Self {
        Self {
            version,
            next_seq: 0,
            raw: [0; MAX_RAW_LEN],
        }
    }

    /// Encodes `message` as a complete wire frame (delimiter included) into `out` and returns
    /// the bytes written. The sequence number advances only on success.
    pub fn encode<'b, M: Serialize>(
        &mut self,
        message: &M,
        out: &'b mut [u8; MAX_FRAME_LEN],
    ) -> Result<&'b [u8], EncodeError> {
        let len = encode_into(self.version, self.next_seq, message, &mut self.raw, out)?;
        self.next_seq = self.next_seq.wrapping_add(1);
        Ok(&out[..len])
    }
}

/// Encodes one wire frame with an explicit version and sequence number; returns its length.
pub fn encode_frame<M: Serialize>(
    version: u8,
    seq: u8,
    message: &M,
    out: &mut [u8; MAX_FRAME_LEN],
) -> Result<usize, EncodeError> {
    encode_into(version, seq, message, &mut [0; MAX_RAW_LEN], out)
}

/// [`encode_frame`], building the raw frame in `raw`.
fn encode_into<M: Serialize>(
    version: u8,
    seq: u8,
    message: &M,
    raw: &mut [u8; MAX_RAW_LEN],
    out: &mut [u8; MAX_FRAME_LEN],
) -> Result<usize, EncodeError> {
    raw[0] = version;
    raw[1] = seq;
    let body_len = postcard::to_slice(
        message,
        &mut raw[FRAME_HEADER_LEN..MAX_RAW_LEN - FRAME_CRC_LEN],
    )
    .map_err(|_| EncodeError::TooLong)?
    .len();
    let crc_at = FRAME_HEADER_LEN + body_len;
    let crc = frame_crc(&raw[..crc_at]);
    raw[crc_at..crc_at + FRAME_CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let raw_len = crc_at + FRAME_CRC_LEN;
    let encoded = cobs::encode(&raw[..raw_len], &mut out[..MAX_FRAME_LEN - 1]);
    out[encoded] = 0;
    Ok(encoded + 1)
}

/// Link-quality counters kept by a [`FrameDecoder`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "std", derive(serde::Serialize))]
pub struct LinkCounters {
    /// Bytes fed to the decoder.
    pub bytes: u64,
    /// Frames decoded successfully.
    pub frames: u64,
    /// Frames with invalid COBS.
    pub cobs_errors: u64,
    /// Frames shorter than header plus CRC (often a fragment of a corrupted frame).
    pub too_short: u64,
    /// Runs of bytes longer than a frame, discarded.
    pub oversize: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Intact frames of another protocol version.
    pub version_errors: u64,
    /// Intact frames whose body did not decode.
    pub body_errors: u64,
    /// Frames missing according to gaps in the sequence numbers.
    pub lost: u64,
    /// Intact frames that arrived with an older sequence number than one already seen
    /// (duplicates or reordering).
    pub out_of_order: u64,
}

impl LinkCounters {
    /// Sum of every kind of decoding error (lost frames excluded).
    pub fn errors(&self) -> u64 {
        self.cobs_errors
            + self.too_short
            + self.oversize
            + self.crc_errors
            + self.version_errors
            + self.body_errors
    }
}

/// Counts lost and out-of-order frames from 8-bit sequence numbers.
#[derive(Debug, Clone, Copy, Default)]
struct SeqTracker {
    expected: Option<u8>,
}

impl SeqTracker {
    fn observe(&mut self, seq: u8, counters: &mut LinkCounters) {
        match self.expected {
            None => self.expected = Some(seq.wrapping_add(1)),
            Some(expected) => {
                let gap = seq.wrapping_sub(expected);
                if gap < 128 {
                    counters.lost += u64::from(gap);
                    self.expected = Some(seq.wrapping_add(1));
                } else {
                    counters.out_of_order += 1;
                }
            }
        }
    }
}

/// Turns a byte stream into verified frames of message type `M`.
///
/// Feed it whatever the link delivered, in any slicing; it buffers at most one frame
/// ([`MAX_FRAME_LEN`] bytes) and never allocates.
#[derive(Debug, Clone)]
pub struct FrameDecoder<M> {
    buf: [u8; MAX_FRAME_LEN],
    len: usize,
    discarding: bool,
    expected_version: u8,
    seq: SeqTracker,
    counters: LinkCounters,
    _message: PhantomData<fn() -> M>,
}

impl<M: DeserializeOwned> Default for FrameDecoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: DeserializeOwned> FrameDecoder<M> {
    /// A decoder for [`PROTOCOL_VERSION`].
    pub fn new() -> Self {
        Self::with_version(PROTOCOL_VERSION)
    }

    /// A decoder that accepts another protocol version.
    pub fn with_version(expected_version: u8) -> Self {
        Self {
            buf: [0; MAX_FRAME_LEN],
            len: 0,
            discarding: false,
            expected_version,
            seq: SeqTracker::default(),
            counters: LinkCounters::default(),
            _message: PhantomData,
        }
    }

    /// Counters since creation or the last [`reset`](Self::reset).
    pub fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    /// Forgets any partial frame, the sequence history and the counters (for a new connection).
    pub fn reset(&mut self) {
        *self = Self::with_version(self.expected_version);
    }

    /// Consumes bytes from the front of `input` up to and including the next frame delimiter
    /// and returns what that frame was, or `None` once `input` is used up (a partial frame
    /// stays buffered for the next call).
    ///
    /// ```
    /// # use waylink_protocol::{FrameDecoder, RobotMessage};
    /// let mut decoder = FrameDecoder::<RobotMessage>::new();
    /// let mut input: &[u8] = &[0x13, 0x37, 0x00];
    /// while let Some(result) = decoder.decode_next(&mut input) {
    ///     assert!(result.is_err());
    /// }
    /// ```
    pub fn decode_next(&mut self, input: &mut &[u8]) -> Option<Result<Frame<M>, FrameError>> {
        while let Some((&byte, rest)) = input.split_first() {
            *input = rest;
            self.counters.bytes += 1;
            if byte != 0 {
                if self.discarding {
                    continue;
                }
                if self.len == MAX_FRAME_LEN - 1 {
                    self.discarding = true;
                    self.len = 0;
                    continue;
                }
                self.buf[self.len] = byte;
                self.len += 1;
                continue;
            }
            if self.discarding {
                self.discarding = false;
                self.counters.oversize += 1;
                return Some(Err(FrameError::Oversize));
            }
            if self.len == 0 {
                continue;
            }
            let len = core::mem::take(&mut self.len);
            let result = self.parse(len);
            if let Err(error) = &result {
                self.count(error);
            } else {
                self.counters.frames += 1;
            }
            return Some(result);
        }
        None
    }

    fn count(&mut self, error: &FrameError) {
        let counter = match error {
            FrameError::Cobs => &mut self.counters.cobs_errors,
            FrameError::TooShort { .. } => &mut self.counters.too_short,
            FrameError::Oversize => &mut self.counters.oversize,
            FrameError::Crc { .. } => &mut self.counters.crc_errors,
            FrameError::Version { .. } => &mut self.counters.version_errors,
            FrameError::Body => &mut self.counters.body_errors,
        };
        *counter += 1;
    }

    fn parse(&mut self, encoded_len: usize) -> Result<Frame<M>, FrameError> {
        let raw_len =
            cobs::decode_in_place(&mut self.buf[..encoded_len]).map_err(|_| FrameError::Cobs)?;
        let raw = &self.buf[..raw_len];
        if raw_len < FRAME_HEADER_LEN + FRAME_CRC_LEN {
            return Err(FrameError::TooShort { len: raw_len });
        }
        let (content, trailer) = raw.split_at(raw_len - FRAME_CRC_LEN);
        let received = u16::from_le_bytes([trailer[0], trailer[1]]);
        let computed = frame_crc(content);
        if received != computed {
            return Err(FrameError::Crc { received, computed });
        }
        let (version, seq) = (content[0], content[1]);
        self.seq.observe(seq, &mut self.counters);
        if version != self.expected_version {
            return Err(FrameError::Version {
                received: version,
                expected: self.expected_version,
            });
        }
        match postcard::take_from_bytes::<M>(&content[FRAME_HEADER_LEN..]) {
            Ok((message, [])) => Ok(Frame { seq, message }),
            _ => Err(FrameError::Body),
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use std::vec::Vec;

    use super::*;
    use crate::message::GroundMessage;

    /// A body of exactly `len` bytes: postcard writes a byte vector as a varint length and
    /// the bytes, so a vector of `len - 2` bytes (two-byte varint from 128) fills `len`.
    fn body_of(len: usize, fill: u8) -> heapless::Vec<u8, 300> {
        let bytes: heapless::Vec<u8, 300> = core::iter::repeat_n(fill, len - 2).collect();
        let mut check = [0u8; 300];
        assert_eq!(postcard::to_slice(&bytes, &mut check).unwrap().len(), len);
        bytes
    }

    fn decode_stream<M: DeserializeOwned>(
        decoder: &mut FrameDecoder<M>,
        mut input: &[u8],
    ) -> Vec<Result<Frame<M>, FrameError>> {
        core::iter::from_fn(|| decoder.decode_next(&mut input)).collect()
    }

    fn wire<M: Serialize>(seq: u8, message: &M) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME_LEN];
        let len = encode_frame(PROTOCOL_VERSION, seq, message, &mut out).unwrap();
        out[..len].to_vec()
    }

    #[test]
    fn the_size_limits_follow_from_the_frame_length() {
        assert_eq!(MAX_RAW_LEN, 254);
        assert_eq!(MAX_BODY_LEN, 250);
    }

    #[test]
    fn a_body_of_the_maximum_length_passes_and_one_byte_more_is_refused() {
        let mut out = [0u8; MAX_FRAME_LEN];
        // Fill bytes without a zero make COBS add its largest overhead; some fill gives a
        // CRC without a zero too, and that frame takes the whole MAX_FRAME_LEN.
        let mut full_length = 0;
        for fill in 1..=255u8 {
            let body = body_of(MAX_BODY_LEN, fill);
            let len = encode_frame(PROTOCOL_VERSION, 7, &body, &mut out).unwrap();
            assert!(len <= MAX_FRAME_LEN);
            assert_eq!(out[len - 1], 0);
            let mut decoder = FrameDecoder::<heapless::Vec<u8, 300>>::new();
            let frames = decode_stream(&mut decoder, &out[..len]);
            assert_eq!(
                frames,
                [Ok(Frame {
                    seq: 7,
                    message: body
                })]
            );
            full_length += usize::from(len == MAX_FRAME_LEN);

            let longer = body_of(MAX_BODY_LEN + 1, fill);
            assert_eq!(
                encode_frame(PROTOCOL_VERSION, 7, &longer, &mut out),
                Err(EncodeError::TooLong)
            );
        }
        assert!(full_length > 0);
    }

    #[test]
    fn the_encoder_numbers_its_frames_and_skips_no_number_on_a_refusal() {
        let mut encoder = FrameEncoder::with_version(9);
        let mut decoder = FrameDecoder::<GroundMessage>::with_version(9);
        let mut out = [0u8; MAX_FRAME_LEN];
        let mut stream = Vec::new();
        for time_ms in [10, 20] {
            let message = GroundMessage::Heartbeat { time_ms };
            stream.extend_from_slice(encoder.encode(&message, &mut out).unwrap());
        }
        assert_eq!(
            encoder.encode(&body_of(MAX_BODY_LEN + 1, 1), &mut out),
            Err(EncodeError::TooLong)
        );
        let message = GroundMessage::Heartbeat { time_ms: 30 };
        stream.extend_from_slice(encoder.encode(&message, &mut out).unwrap());
        let seqs: Vec<_> = decode_stream(&mut decoder, &stream)
            .into_iter()
            .map(|frame| frame.unwrap().seq)
            .collect();
        assert_eq!(seqs, [0, 1, 2]);
        assert_eq!(decoder.counters().lost, 0);
    }

    #[test]
    fn a_decoder_for_another_version_refuses_the_current_one() {
        let mut decoder = FrameDecoder::<GroundMessage>::with_version(PROTOCOL_VERSION + 1);
        let frames = decode_stream(
            &mut decoder,
            &wire(0, &GroundMessage::Heartbeat { time_ms: 1 }),
        );
        assert_eq!(
            frames,
            [Err(FrameError::Version {
                received: PROTOCOL_VERSION,
                expected: PROTOCOL_VERSION + 1
            })]
        );
    }

    #[test]
    fn an_empty_body_is_a_frame_of_header_and_crc() {
        let frame = wire(3, &());
        let mut decoder = FrameDecoder::<()>::new();
        assert_eq!(
            decode_stream(&mut decoder, &frame),
            [Ok(Frame {
                seq: 3,
                message: ()
            })]
        );
        // One byte less is too short, whatever the CRC.
        let mut short = [0u8; 8];
        let len = cobs::encode(&[PROTOCOL_VERSION, 3, 0x55], &mut short);
        let mut stream = short[..len].to_vec();
        stream.push(0);
        assert_eq!(
            decode_stream(&mut decoder, &stream),
            [Err(FrameError::TooShort { len: 3 })]
        );
        assert_eq!(decoder.counters().too_short, 1);
    }

    #[test]
    fn a_run_one_byte_longer_than_a_frame_is_discarded() {
        let mut stream = std::vec![0x55u8; MAX_FRAME_LEN];
        stream.push(0);
        let mut decoder = FrameDecoder::<GroundMessage>::new();
        assert_eq!(
            decode_stream(&mut decoder, &stream),
            [Err(FrameError::Oversize)]
        );
        assert_eq!(decoder.counters().oversize, 1);
        assert_eq!(decoder.counters().bytes, stream.len() as u64);
    }

    #[test]
    fn trailing_bytes_after_the_message_make_a_body_error() {
        let frame = wire(0, &(GroundMessage::Heartbeat { time_ms: 5 }, 1u8));
        let mut decoder = FrameDecoder::<GroundMessage>::new();
        assert_eq!(decode_stream(&mut decoder, &frame), [Err(FrameError::Body)]);
        assert_eq!(decoder.counters().body_errors, 1);
        assert_eq!(decoder.counters().frames, 0);
    }

    #[test]
    fn errors_sum_every_decoding_error_but_not_lost_or_reordered_frames() {
        let counters = LinkCounters {
            bytes: 1000,
            frames: 500,
            cobs_errors: 1,
            too_short: 2,
            oversize: 4,
            crc_errors: 8,
            version_errors: 16,
            body_errors: 32,
            lost: 64,
            out_of_order: 128,
        };
        assert_eq!(counters.errors(), 63);
        assert_eq!(LinkCounters::default().errors(), 0);
    }

    fn sequence_counters(seqs: &[u8]) -> LinkCounters {
        let mut decoder = FrameDecoder::<()>::new();
        let stream: Vec<u8> = seqs.iter().flat_map(|&seq| wire(seq, &())).collect();
        let frames = decode_stream(&mut decoder, &stream);
        assert!(frames.iter().all(Result::is_ok));
        *decoder.counters()
    }

    #[test]
    fn a_gap_of_half_the_sequence_space_counts_as_reordering() {
        // After 0 the decoder expects 1: 128 is 127 ahead (lost), 129 is 128 ahead (older).
        let ahead = sequence_counters(&[0, 128]);
        assert_eq!((ahead.lost, ahead.out_of_order), (127, 0));
        let behind = sequence_counters(&[0, 129]);
        assert_eq!((behind.lost, behind.out_of_order), (0, 1));
        // A reordered frame does not move the expectation.
        let resumed = sequence_counters(&[5, 4, 6]);
        assert_eq!((resumed.lost, resumed.out_of_order), (0, 1));
    }

    #[test]
    fn reset_forgets_a_partial_frame_the_sequence_and_the_counters() {
        let hello = GroundMessage::Hello {
            protocol_version: PROTOCOL_VERSION,
        };
        let mut decoder = FrameDecoder::<GroundMessage>::new();
        let first = wire(200, &GroundMessage::Heartbeat { time_ms: 1 });
        let second = wire(201, &GroundMessage::Heartbeat { time_ms: 2 });
        assert_eq!(decode_stream(&mut decoder, &first).len(), 1);
        // The previous client left half a frame behind.
        assert!(decode_stream(&mut decoder, &second[..4]).is_empty());
        decoder.reset();
        assert_eq!(*decoder.counters(), LinkCounters::default());
        let frames = decode_stream(&mut decoder, &wire(0, &hello));
        assert_eq!(
            frames,
            [Ok(Frame {
                seq: 0,
                message: hello
            })]
        );
        let counters = decoder.counters();
        assert_eq!(
            (counters.frames, counters.lost, counters.errors()),
            (1, 0, 0)
        );
    }
}
