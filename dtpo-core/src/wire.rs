//! The byte stream between a controller and its plant: postcard frames with COBS framing.
//!
//! Each frame is a postcard message, COBS-encoded, followed by one `0x00` delimiter (postcard's
//! `to_slice_cobs`). The plant sends a [`SensorFrame`] with its `N` measurements (`f64`, as
//! [`Env::measure`](crate::env::Env::measure) takes them); the controller answers every delimited
//! chunk it receives with exactly one [`ActuatorFrame`] of `M` commands (`f32`, the plant's
//! action). A chunk that does not decode (corrupted, truncated, empty, longer than the
//! controller's buffer, with too few or too many values, or with a non-finite measurement) gets
//! the documented safe action: zero commands, a [`Status`] saying why, and an incremented error
//! counter. The next good frame is answered normally.
//!
//! The values are postcard tuples, one after another with no length prefix, so Pendulum's frames
//! (`N = 2`: θ, θ̇; `M = 1`: the torque) are byte for byte those of the two-field structs this
//! module had before it took any size; only the controller's and the plant's agreement on `N`
//! and `M` says how many there are, and a frame of another size is rejected
//! ([`DecodeError::WrongSize`], or [`DecodeError::Malformed`] when too short to decode).
//!
//! Every frame carries a CRC-16/CCITT-FALSE of its postcard-encoded fields, so that a corrupted
//! float that still decodes is caught instead of being acted on.
//!
//! The device side works on arrays ([`encode`], [`decode`] with a buffer of a size fixed at
//! compile time, see [`frame_len`]); the host, whose sizes come from the plant at run time, on
//! slices ([`Sensors`], [`encode_with`], [`decode_commands`]): the same bytes, and no allocation
//! on either side.

use core::fmt;
use serde::de::{self, DeserializeOwned, DeserializeSeed, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Pendulum's frame buffer, delimiter included: more than its frames need
/// ([`frame_len`]`(2, 1)` is 26), and the size the rig's oversized chunks are measured against.
pub const MAX_FRAME: usize = 64;

/// Postcard's longest `u32` varint (the sequence number, the error counter).
const VARINT_U32: usize = 5;
/// Postcard's longest `u16` varint (the CRC).
const VARINT_U16: usize = 3;
/// A [`Status`] (a one-byte varint while it has fewer than 128 variants).
const STATUS: usize = 1;

/// COBS of `raw` bytes (one overhead byte per started 254) and the delimiter.
const fn cobs_len(raw: usize) -> usize {
    raw + raw / 254 + 1 + 1
}

/// The longest encoded [`SensorFrame`] of `n` measurements, delimiter included.
pub const fn sensor_frame_len(n: usize) -> usize {
    cobs_len(VARINT_U32 + 8 * n + VARINT_U16)
}

/// The longest encoded [`ActuatorFrame`] of `m` commands, delimiter included.
pub const fn actuator_frame_len(m: usize) -> usize {
    cobs_len(VARINT_U32 + 4 * m + STATUS + VARINT_U32 + VARINT_U16)
}

/// The buffer a controller of `n` measurements and `m` commands needs, delimiter included: the
/// longer of its two frames. A controller checks its own buffer against it at compile time.
pub const fn frame_len(n: usize, m: usize) -> usize {
    let (s, a) = (sensor_frame_len(n), actuator_frame_len(m));
    if s > a { s } else { a }
}

/// What the device measures: `N` values, in the plant's [`Env::measure`](crate::env::Env::measure)
/// order (Pendulum: an encoder's θ and a gyro's θ̇).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorFrame<const N: usize> {
    /// Sequence number, echoed by the answer.
    pub seq: u32,
    /// The measurements.
    pub measured: [f64; N],
}

/// Why the controller answered as it did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Status {
    /// The policy's commands for a good frame.
    Ok,
    /// The chunk did not decode as a sensor frame (garbage, truncated, or too few values).
    BadFrame,
    /// The chunk decoded but failed its CRC.
    BadCrc,
    /// The chunk was longer than the controller's buffer.
    Oversized,
    /// An empty chunk (two delimiters in a row).
    Empty,
    /// A measurement was NaN or infinite.
    NotFinite,
    /// The chunk decoded with bytes left over: more values than the controller reads (a frame
    /// for another plant).
    WrongSize,
}

/// The controller's answer: `M` commands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatorFrame<const M: usize> {
    /// The answered frame's sequence number (the last good one for a bad chunk).
    pub seq: u32,
    /// The commands to apply (all 0 for the safe action): Pendulum's torque, a discrete plant's
    /// action index.
    pub commands: [f32; M],
    /// Why.
    pub status: Status,
    /// Bad chunks seen so far.
    pub errors: u32,
}

impl<const M: usize> ActuatorFrame<M> {
    /// The safe action: all commands zero.
    pub fn safe(seq: u32, status: Status, errors: u32) -> Self {
        ActuatorFrame {
            seq,
            commands: [0.0; M],
            status,
            errors,
        }
    }
}

/// A sensor frame of a size known at run time, as the host sends it: the same bytes as the
/// [`SensorFrame`] of `measured.len()` values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensors<'a> {
    /// Sequence number.
    pub seq: u32,
    /// The measurements.
    pub measured: &'a [f64],
}

/// An actuator frame of a size known at run time: the same bytes as the [`ActuatorFrame`] of
/// `commands.len()` values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Commands<'a> {
    /// The answered sequence number.
    pub seq: u32,
    /// The commands.
    pub commands: &'a [f32],
    /// Why.
    pub status: Status,
    /// Bad chunks seen so far.
    pub errors: u32,
}

/// An actuator frame's fields but its commands, which [`decode_commands`] writes into the
/// caller's slice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Answer {
    /// The answered sequence number.
    pub seq: u32,
    /// Why.
    pub status: Status,
    /// Bad chunks seen so far.
    pub errors: u32,
}

/// Values as a postcard tuple: one after another, no length prefix.
///
/// The loops here and in [`Fill`] take two values at a time: opt-level `s` (the firmware's)
/// unrolls no loop, and a loop that runs at most once is none, so the common sizes (1 to 3)
/// compile to the straight-line code of a struct with named fields.
struct Tuple<'a, T>(&'a [T]);

impl<T: Serialize> Serialize for Tuple<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(self.0.len())?;
        let mut pairs = self.0.chunks_exact(2);
        for pair in &mut pairs {
            if let [a, b] = pair {
                t.serialize_element(a)?;
                t.serialize_element(b)?;
            }
        }
        for v in pairs.remainder() {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl Serialize for Sensors<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (self.seq, Tuple(self.measured)).serialize(s)
    }
}

impl Serialize for Commands<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (self.seq, Tuple(self.commands), self.status, self.errors).serialize(s)
    }
}

impl<const N: usize> Serialize for SensorFrame<N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Sensors {
            seq: self.seq,
            measured: &self.measured,
        }
        .serialize(s)
    }
}

impl<const M: usize> Serialize for ActuatorFrame<M> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Commands {
            seq: self.seq,
            commands: &self.commands,
            status: self.status,
            errors: self.errors,
        }
        .serialize(s)
    }
}

/// Reads a tuple of exactly `self.0.len()` values into the slice.
struct Fill<'a, T>(&'a mut [T]);

impl<'de, T: Deserialize<'de>> DeserializeSeed<'de> for Fill<'_, T> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_tuple(self.0.len(), self)
    }
}

impl<'de, T: Deserialize<'de>> Visitor<'de> for Fill<'_, T> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} values", self.0.len())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let mut next = |slot: &mut T| -> Result<(), A::Error> {
            *slot = seq
                .next_element()?
                .ok_or_else(|| de::Error::invalid_length(0, &"one value per slot"))?;
            Ok(())
        };
        let mut pairs = self.0.chunks_exact_mut(2);
        for pair in &mut pairs {
            if let [a, b] = pair {
                next(a)?;
                next(b)?;
            }
        }
        for slot in pairs.into_remainder() {
            next(slot)?;
        }
        Ok(())
    }
}

/// The next element of a frame's tuple, or the error for a short one.
fn element<'de, T: Deserialize<'de>, A: SeqAccess<'de>>(seq: &mut A, i: usize) -> Result<T, A::Error> {
    seq.next_element()?
        .ok_or_else(|| de::Error::invalid_length(i, &"a whole frame"))
}

/// Element `i` of a frame's tuple, the values' tuple read into `values`, or the error for a short
/// frame.
fn fill<'de, T: Deserialize<'de>, A: SeqAccess<'de>>(seq: &mut A, i: usize, values: &mut [T]) -> Result<(), A::Error> {
    seq.next_element_seed(Fill(values))?
        .ok_or_else(|| de::Error::invalid_length(i, &"a whole frame"))
}

/// A sensor frame whose measurements go into the slice; the value is the sequence number.
struct SensorsSeed<'a>(&'a mut [f64]);

impl<'de> DeserializeSeed<'de> for SensorsSeed<'_> {
    type Value = u32;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<u32, D::Error> {
        d.deserialize_tuple(2, self)
    }
}

impl<'de> Visitor<'de> for SensorsSeed<'_> {
    type Value = u32;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a sensor frame of {} measurements", self.0.len())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<u32, A::Error> {
        let n = element(&mut seq, 0)?;
        fill(&mut seq, 1, self.0)?;
        Ok(n)
    }
}

/// An actuator frame whose commands go into the slice.
struct CommandsSeed<'a>(&'a mut [f32]);

impl<'de> DeserializeSeed<'de> for CommandsSeed<'_> {
    type Value = Answer;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Answer, D::Error> {
        d.deserialize_tuple(4, self)
    }
}

impl<'de> Visitor<'de> for CommandsSeed<'_> {
    type Value = Answer;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "an actuator frame of {} commands", self.0.len())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Answer, A::Error> {
        let n = element(&mut seq, 0)?;
        fill(&mut seq, 1, self.0)?;
        Ok(Answer {
            seq: n,
            status: element(&mut seq, 2)?,
            errors: element(&mut seq, 3)?,
        })
    }
}

impl<'de, const N: usize> Deserialize<'de> for SensorFrame<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut measured = [0.0; N];
        let seq = SensorsSeed(&mut measured).deserialize(d)?;
        Ok(SensorFrame { seq, measured })
    }
}

impl<'de, const M: usize> Deserialize<'de> for ActuatorFrame<M> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut commands = [0.0; M];
        let Answer { seq, status, errors } = CommandsSeed(&mut commands).deserialize(d)?;
        Ok(ActuatorFrame {
            seq,
            commands,
            status,
            errors,
        })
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

/// Why a chunk could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Not a postcard/COBS frame of the expected type (garbage, truncated, too few values).
    Malformed,
    /// It decoded, but the CRC does not match: corrupted in transit.
    Crc,
    /// It decoded with bytes left over: a frame with more values than expected.
    WrongSize,
}

/// The CRC of `frame`'s postcard encoding, made in `scratch`.
fn checksum<T: Serialize + ?Sized>(frame: &T, scratch: &mut [u8]) -> Result<u16, postcard::Error> {
    Ok(crc16(postcard::to_slice(frame, scratch)?))
}

/// Encodes `frame` with its CRC, COBS and the delimiter into `buf`; `scratch` holds the
/// frame's encoding while the CRC is computed (a buffer as long as `buf` always does). For
/// frames of run-time size: [`Sensors`] and [`Commands`].
pub fn encode_with<'b, T: Serialize + ?Sized>(
    frame: &T,
    scratch: &mut [u8],
    buf: &'b mut [u8],
) -> Result<&'b mut [u8], postcard::Error> {
    let crc = checksum(frame, scratch)?;
    postcard::to_slice_cobs(&(frame, crc), buf)
}

/// Encodes `frame` with its CRC, COBS and the delimiter into `buf`, with no other memory than
/// a scratch buffer of the same size on the stack.
pub fn encode<'b, T: Serialize, const BUF: usize>(
    frame: &T,
    buf: &'b mut [u8; BUF],
) -> Result<&'b mut [u8], postcard::Error> {
    encode_with(frame, &mut [0u8; BUF], buf)
}

/// Decodes the COBS in `chunk` in place and reads a frame with `read`, then its CRC; the frame
/// must end the chunk.
fn read_checked<V>(
    chunk: &mut [u8],
    read: impl for<'de> FnOnce(&mut postcard::Deserializer<'de, postcard::de_flavors::Slice<'de>>) -> postcard::Result<V>,
) -> Result<(V, u16), DecodeError> {
    let len = cobs::decode_in_place(chunk).map_err(|_| DecodeError::Malformed)?;
    let body = chunk.get(..len).ok_or(DecodeError::Malformed)?;
    let mut de = postcard::Deserializer::from_bytes(body);
    let frame = read(&mut de).map_err(|_| DecodeError::Malformed)?;
    let crc = u16::deserialize(&mut de).map_err(|_| DecodeError::Malformed)?;
    match de.finalize() {
        Ok([]) => Ok((frame, crc)),
        _ => Err(DecodeError::WrongSize),
    }
}

/// Decodes one COBS chunk (delimiter optional) in place and checks its size and CRC, with a
/// scratch buffer of `BUF` bytes (the controller's frame buffer) on the stack.
pub fn decode<T: Serialize + DeserializeOwned, const BUF: usize>(chunk: &mut [u8]) -> Result<T, DecodeError> {
    let (frame, crc) = read_checked(chunk, |de| T::deserialize(de))?;
    match checksum(&frame, &mut [0u8; BUF]) {
        Ok(c) if c == crc => Ok(frame),
        _ => Err(DecodeError::Crc),
    }
}

/// Decodes one actuator frame of `commands.len()` commands (the host's side, sizes known at
/// run time) in place, writing the commands into `commands`; checks size and CRC as [`decode`].
/// `commands` holds garbage after an error.
pub fn decode_commands(chunk: &mut [u8], commands: &mut [f32]) -> Result<Answer, DecodeError> {
    let (answer, crc) = read_checked(chunk, |de| CommandsSeed(&mut *commands).deserialize(de))?;
    let frame = Commands {
        seq: answer.seq,
        commands: &*commands,
        status: answer.status,
        errors: answer.errors,
    };
    // The decoded bytes are no longer needed: the chunk, as long as the frame, is the scratch.
    match checksum(&frame, chunk) {
        Ok(c) if c == crc => Ok(answer),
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
    use rand_core::{Rng, SeedableRng};
    use std::vec::Vec;

    /// The frames as this module declared them before they had sizes (derived, two fields).
    mod legacy {
        use serde::Serialize;

        #[derive(Clone, Copy, Serialize)]
        pub struct SensorFrame {
            pub seq: u32,
            pub theta: f64,
            pub theta_dot: f64,
        }

        #[derive(Clone, Copy, Serialize)]
        pub enum Status {
            Ok,
            BadFrame,
            BadCrc,
            Oversized,
            Empty,
            NotFinite,
        }

        #[derive(Clone, Copy, Serialize)]
        pub struct ActuatorFrame {
            pub seq: u32,
            pub torque: f32,
            pub status: Status,
            pub errors: u32,
        }

        #[derive(Serialize)]
        pub struct Checked<T> {
            pub frame: T,
            pub crc: u16,
        }

        /// The old `encode`: CRC of the frame's postcard, then frame and CRC in COBS.
        pub fn encode<T: Serialize>(frame: T) -> std::vec::Vec<u8> {
            let (mut scratch, mut buf) = ([0u8; 64], [0u8; 64]);
            let crc = super::crc16(postcard::to_slice(&frame, &mut scratch).unwrap());
            postcard::to_slice_cobs(&Checked { frame, crc }, &mut buf)
                .unwrap()
                .to_vec()
        }
    }

    fn rng(seed: u64) -> rand_xoshiro::Xoshiro256PlusPlus {
        rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed)
    }

    /// Any bit pattern, NaNs and infinities included, and a few sequence-number sizes.
    fn any_f64(r: &mut impl Rng) -> f64 {
        f64::from_bits(r.next_u64())
    }

    fn any_seq(r: &mut impl Rng) -> u32 {
        r.next_u32() >> (r.next_u32() % 32)
    }

    fn encoded<T: Serialize>(frame: &T) -> Vec<u8> {
        let mut buf = [0u8; 256];
        encode(frame, &mut buf).unwrap().to_vec()
    }

    const STATUSES: [(Status, legacy::Status); 6] = [
        (Status::Ok, legacy::Status::Ok),
        (Status::BadFrame, legacy::Status::BadFrame),
        (Status::BadCrc, legacy::Status::BadCrc),
        (Status::Oversized, legacy::Status::Oversized),
        (Status::Empty, legacy::Status::Empty),
        (Status::NotFinite, legacy::Status::NotFinite),
    ];

    #[test]
    fn pendulum_frames_are_byte_for_byte_the_two_field_frames_of_before() {
        let mut r = rng(1);
        for i in 0..2000 {
            let (seq, theta, theta_dot) = (any_seq(&mut r), any_f64(&mut r), any_f64(&mut r));
            let new = encoded(&SensorFrame {
                seq,
                measured: [theta, theta_dot],
            });
            assert_eq!(new, legacy::encode(legacy::SensorFrame { seq, theta, theta_dot }));
            let (status, old_status) = STATUSES[i % STATUSES.len()];
            let (torque, errors) = (f32::from_bits(r.next_u32()), any_seq(&mut r));
            let new = encoded(&ActuatorFrame {
                seq,
                commands: [torque],
                status,
                errors,
            });
            let old = legacy::encode(legacy::ActuatorFrame {
                seq,
                torque,
                status: old_status,
                errors,
            });
            assert_eq!(new, old);
        }
    }

    #[test]
    fn the_hosts_slice_frames_are_the_devices_array_frames() {
        let mut r = rng(2);
        let mut scratch = [0u8; 256];
        let mut buf = [0u8; 256];
        for _ in 0..500 {
            let seq = any_seq(&mut r);
            let measured: [f64; 5] = core::array::from_fn(|_| any_f64(&mut r));
            let host = encode_with(
                &Sensors {
                    seq,
                    measured: &measured,
                },
                &mut scratch,
                &mut buf,
            )
            .unwrap()
            .to_vec();
            let device = SensorFrame { seq, measured };
            assert_eq!(host, encoded(&device));
            let mut chunk = host.clone();
            let got: SensorFrame<5> = decode::<_, 256>(&mut chunk).unwrap();
            assert_eq!(got.measured.map(f64::to_bits), measured.map(f64::to_bits));

            let frame = ActuatorFrame {
                seq,
                commands: [f32::from_bits(r.next_u32()), f32::from_bits(r.next_u32()), 0.5],
                status: Status::WrongSize,
                errors: r.next_u32(),
            };
            let bytes = encoded(&frame);
            let mut commands = [0.0f32; 3];
            let answer = decode_commands(&mut bytes.clone(), &mut commands).unwrap();
            assert_eq!(
                (answer.seq, answer.status, answer.errors),
                (frame.seq, frame.status, frame.errors)
            );
            assert_eq!(commands.map(f32::to_bits), frame.commands.map(f32::to_bits));
            let view = Commands {
                seq,
                commands: &frame.commands,
                status: frame.status,
                errors: frame.errors,
            };
            assert_eq!(encode_with(&view, &mut scratch, &mut buf).unwrap().to_vec(), bytes);
        }
    }

    #[test]
    fn a_frame_of_another_size_is_rejected() {
        let mut three = encoded(&SensorFrame {
            seq: 9,
            measured: [1.0, 2.0, 3.0],
        });
        let mut one = encoded(&SensorFrame {
            seq: 9,
            measured: [1.0],
        });
        let mut two = encoded(&SensorFrame {
            seq: 9,
            measured: [1.0, 2.0],
        });
        assert_eq!(decode::<SensorFrame<2>, 64>(&mut three), Err(DecodeError::WrongSize));
        assert_eq!(decode::<SensorFrame<2>, 64>(&mut one), Err(DecodeError::Malformed));
        assert!(decode::<SensorFrame<2>, 64>(&mut two).is_ok());
        // and on the host: answers of 2 commands read as 1 or 3
        let answer = encoded(&ActuatorFrame {
            seq: 4,
            commands: [0.25f32, -0.5],
            status: Status::Ok,
            errors: 0,
        });
        assert_eq!(
            decode_commands(&mut answer.clone(), &mut [0.0; 1]),
            Err(DecodeError::WrongSize)
        );
        assert_eq!(
            decode_commands(&mut answer.clone(), &mut [0.0; 3]),
            Err(DecodeError::Malformed)
        );
        assert!(decode_commands(&mut answer.clone(), &mut [0.0; 2]).is_ok());
    }

    #[test]
    fn frame_len_bounds_every_frame() {
        let mut r = rng(3);
        // Values without zero bytes make COBS's overhead largest; 40 f64 cross its 254-byte block.
        let no_zero = |r: &mut rand_xoshiro::Xoshiro256PlusPlus| loop {
            let v = r.next_u64();
            if v.to_le_bytes().iter().all(|b| *b != 0) {
                return v;
            }
        };
        for n in 0..=40usize {
            let measured: Vec<f64> = (0..n).map(|_| f64::from_bits(no_zero(&mut r))).collect();
            let commands: Vec<f32> = (0..n)
                .map(|_| f32::from_bits(no_zero(&mut r) as u32 | 0x0101_0101))
                .collect();
            let (mut scratch, mut buf) = ([0u8; 512], [0u8; 512]);
            let s = encode_with(
                &Sensors {
                    seq: u32::MAX,
                    measured: &measured,
                },
                &mut scratch,
                &mut buf,
            )
            .unwrap()
            .len();
            assert!(s <= sensor_frame_len(n), "{n}: {s} > {}", sensor_frame_len(n));
            let a = Commands {
                seq: u32::MAX,
                commands: &commands,
                status: Status::WrongSize,
                errors: u32::MAX,
            };
            let a = encode_with(&a, &mut scratch, &mut buf).unwrap().len();
            assert!(a <= actuator_frame_len(n), "{n}: {a} > {}", actuator_frame_len(n));
            assert!(frame_len(n, n) >= s.max(a));
        }
        assert_eq!((sensor_frame_len(2), actuator_frame_len(1)), (26, 20));
        assert!(frame_len(2, 1) <= MAX_FRAME);
    }

    #[test]
    fn frames_round_trip_and_split_at_delimiters() {
        let f = SensorFrame {
            seq: 7,
            measured: [-3.25, 0.125],
        };
        let bytes = encoded(&f);
        assert_eq!(*bytes.last().unwrap(), 0);
        assert!(bytes[..bytes.len() - 1].iter().all(|b| *b != 0));
        let mut reader = FrameReader::<MAX_FRAME>::new();
        let mut got = Vec::new();
        for b in bytes.iter().chain(bytes.iter()) {
            if let Some(Chunk::Frame(chunk)) = reader.push(*b) {
                got.push(decode::<SensorFrame<2>, MAX_FRAME>(chunk).unwrap());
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
            Some(Chunk::Frame(c)) => assert!(decode::<SensorFrame<2>, 8>(c).is_err()),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_flipped_bit_that_still_decodes_fails_the_crc() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
        let f = SensorFrame {
            seq: 1,
            measured: [1.1, 2.3],
        };
        let mut bytes = encoded(&f);
        // flip a bit inside theta's mantissa (well inside the COBS body, not a code byte)
        bytes[5] ^= 0x01;
        if bytes[5] == 0 {
            bytes[5] = 0x80;
        }
        assert_eq!(
            decode::<SensorFrame<2>, MAX_FRAME>(&mut bytes.clone()),
            Err(DecodeError::Crc)
        );
        let answer = ActuatorFrame {
            seq: 1,
            commands: [1.1f32, 2.3],
            status: Status::Ok,
            errors: 0,
        };
        let mut bytes = encoded(&answer);
        // inside the first command's mantissa (1.1f32 has no zero byte: no COBS code there)
        bytes[3] ^= 0x01;
        assert_eq!(decode_commands(&mut bytes, &mut [0.0; 2]), Err(DecodeError::Crc));
    }
}
