//! The byte stream between a controller and its plant: postcard frames with COBS framing.
//!
//! Each frame is a postcard message, COBS-encoded, followed by one `0x00` delimiter (postcard's
//! `to_slice_cobs`). The plant sends a [`SensorFrame`] with the measured angle and velocity; the
//! controller answers every delimited chunk it receives with exactly one [`ActuatorFrame`]. A chunk
//! that does not decode (corrupted, truncated, empty, longer than [`MAX_FRAME`], or with a
//! non-finite measurement) gets the documented safe action: zero torque, a [`Status`] saying why,
//! and an incremented error counter. The next good frame is answered normally.
//!
//! Every frame carries a CRC-16/CCITT-FALSE of its postcard-encoded fields, so that a corrupted
//! float that still decodes is caught instead of being acted on.

use serde::{Deserialize, Serialize};

/// The longest encoded frame, delimiter included.
pub const MAX_FRAME: usize = 64;

/// What an encoder and a gyro measure.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorFrame {
    /// Sequence number, echoed by the answer.
    pub seq: u32,
    /// Angle in radians (0 upright), unwrapped.
    pub theta: f64,
    /// Angular velocity in radians per second.
    pub theta_dot: f64,
}

/// Why the controller answered as it did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Status {
    /// The policy's torque for a good frame.
    Ok,
    /// The chunk did not decode as a sensor frame.
    BadFrame,
    /// The chunk decoded but failed its CRC.
    BadCrc,
    /// The chunk was longer than [`MAX_FRAME`].
    Oversized,
    /// An empty chunk (two delimiters in a row).
    Empty,
    /// The measurement was NaN or infinite.
    NotFinite,
}

/// The controller's answer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActuatorFrame {
    /// The answered frame's sequence number (the last good one for a bad chunk).
    pub seq: u32,
    /// Torque to apply (0 for the safe action).
    pub torque: f32,
    /// Why.
    pub status: Status,
    /// Bad chunks seen so far.
    pub errors: u32,
}

impl ActuatorFrame {
    /// The safe action: zero torque.
    pub fn safe(seq: u32, status: Status, errors: u32) -> Self {
        ActuatorFrame {
            seq,
            torque: 0.0,
            status,
            errors,
        }
    }
}

/// CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF).
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for b in bytes {
        crc ^= u16::from(*b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

#[derive(Serialize, Deserialize)]
struct Checked<T> {
    frame: T,
    crc: u16,
}

/// Why a chunk could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Not a postcard/COBS frame of the expected type.
    Malformed,
    /// It decoded, but the CRC does not match: corrupted in transit.
    Crc,
}

fn checksum<T: Serialize>(frame: &T) -> Result<u16, postcard::Error> {
    let mut scratch = [0u8; MAX_FRAME];
    Ok(crc16(postcard::to_slice(frame, &mut scratch)?))
}

/// Encodes `frame` with its CRC, COBS and the delimiter into `buf`.
pub fn encode<'b, T: Serialize + Copy>(frame: &T, buf: &'b mut [u8]) -> Result<&'b mut [u8], postcard::Error> {
    let crc = checksum(frame)?;
    postcard::to_slice_cobs(&Checked { frame: *frame, crc }, buf)
}

/// Decodes one COBS chunk (delimiter optional) in place and checks its CRC.
pub fn decode<T: Serialize + for<'de> Deserialize<'de>>(chunk: &mut [u8]) -> Result<T, DecodeError> {
    let checked: Checked<T> = postcard::from_bytes_cobs(chunk).map_err(|_| DecodeError::Malformed)?;
    match checksum(&checked.frame) {
        Ok(crc) if crc == checked.crc => Ok(checked.frame),
        _ => Err(DecodeError::Crc),
    }
}

/// A complete chunk out of the byte stream.
#[derive(Debug, PartialEq, Eq)]
pub enum Chunk<'a> {
    /// The bytes up to a delimiter (without it).
    Frame(&'a mut [u8]),
    /// A chunk that overflowed the buffer; its bytes were dropped up to the delimiter.
    Oversized,
}

/// Splits a byte stream at `0x00` delimiters into chunks of at most `N` bytes, with no allocation.
#[derive(Debug, Default)]
pub struct FrameReader<const N: usize> {
    buf: heapless::Vec<u8, N>,
    overflowed: bool,
    /// The last chunk was handed out; clear before the next byte.
    handed_out: bool,
}

impl<const N: usize> FrameReader<N> {
    /// An empty reader.
    pub const fn new() -> Self {
        FrameReader {
            buf: heapless::Vec::new(),
            overflowed: false,
            handed_out: false,
        }
    }

    /// Feeds one byte; returns a chunk when `byte` is a delimiter. The returned slice borrows the
    /// reader's buffer until the next call.
    pub fn push(&mut self, byte: u8) -> Option<Chunk<'_>> {
        if core::mem::replace(&mut self.handed_out, false) {
            self.buf.clear();
        }
        if byte == 0 {
            self.handed_out = true;
            if core::mem::replace(&mut self.overflowed, false) {
                return Some(Chunk::Oversized);
            }
            return Some(Chunk::Frame(self.buf.as_mut_slice()));
        }
        if self.overflowed || self.buf.push(byte).is_err() {
            self.overflowed = true;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_and_split_at_delimiters() {
        let f = SensorFrame {
            seq: 7,
            theta: -3.25,
            theta_dot: 0.125,
        };
        let mut buf = [0u8; MAX_FRAME];
        let bytes = encode(&f, &mut buf).unwrap().to_vec();
        assert_eq!(*bytes.last().unwrap(), 0);
        assert!(bytes[..bytes.len() - 1].iter().all(|b| *b != 0));
        let mut reader = FrameReader::<MAX_FRAME>::new();
        let mut got = std::vec::Vec::new();
        for b in bytes.iter().chain(bytes.iter()) {
            if let Some(Chunk::Frame(chunk)) = reader.push(*b) {
                got.push(decode::<SensorFrame>(chunk).unwrap());
            }
        }
        assert_eq!(got, [f, f]);
    }

    #[test]
    fn oversized_and_garbage_chunks_are_reported_not_panicked_on() {
        let mut reader = FrameReader::<8>::new();
        for b in 1..=20u8 {
            assert!(reader.push(b).is_none());
        }
        assert_eq!(reader.push(0), Some(Chunk::Oversized));
        assert_eq!(reader.push(0), Some(Chunk::Frame(&mut [])));
        for b in [3u8, 0xff, 0xff] {
            reader.push(b);
        }
        match reader.push(0) {
            Some(Chunk::Frame(c)) => assert!(decode::<SensorFrame>(c).is_err()),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_flipped_bit_that_still_decodes_fails_the_crc() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
        let f = SensorFrame {
            seq: 1,
            theta: 1.1,
            theta_dot: 2.3,
        };
        let mut buf = [0u8; MAX_FRAME];
        let mut bytes = encode(&f, &mut buf).unwrap().to_vec();
        // flip a bit inside theta's mantissa (well inside the COBS body, not a code byte)
        bytes[5] ^= 0x01;
        if bytes[5] == 0 {
            bytes[5] = 0x80;
        }
        assert_eq!(decode::<SensorFrame>(&mut bytes), Err(DecodeError::Crc));
    }
}
