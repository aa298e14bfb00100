//! The message mechanism: what every message between moca's nodes is and starts with.
//!
//! A message is fixed-size, `#[repr(C)]`, `Copy` and `ZeroCopySend`, holds plain `f64`/`u32`/
//! `u64` arrays (no nalgebra or glam type crosses a process) and has no implicit padding, so its
//! bytes are fully defined (checksums and byte-identical recordings depend on it).
//! Enumerations travel as `u32` codes with checked accessors: a value read from shared memory
//! is input, never trusted to be a valid Rust enum. `#[type_name]` fixes the name iceoryx2
//! compares when a port opens a service, so separate binaries agree on a type even when the
//! Rust path differs; its `.vN` suffix changes when the layout does.
//!
//! The runtime's own messages are here ([`LoopStatsMsg`], the demo's); the application's
//! catalogue is the `moca-msgs` crate, declared with [`message!`](crate::message).

mod demo;
mod loop_stats;

pub use demo::{DemoCommand, DemoState};
pub use iceoryx2::prelude::ZeroCopySend;
pub use loop_stats::{fixed_name, Distribution, LoopStatsMsg, LOOP_NAME_LEN};

/// The header every message starts with.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("moca.Header.v1")]
pub struct Header {
    /// Sequence number, starting at 1 for the first message a writer sends; 0 means "never written".
    pub seq: u64,
    /// Time of the data, in ns of CLOCK_MONOTONIC (or of the lockstep's virtual clock).
    pub stamp_ns: u64,
    /// Identifier of the writer, see [`crate::topic::source_id`].
    pub source: u32,
    /// Keeps the header free of implicit padding; always 0.
    pub reserved: u32,
}

impl Header {
    /// Fills the header as a writer does: its sequence number, the data's time, itself.
    pub fn stamp(&mut self, seq: u64, stamp_ns: u64, source: u32) {
        *self = Header {
            seq,
            stamp_ns,
            source,
            reserved: 0,
        };
    }
}

/// Implemented by every message type: access to its header, and a valid all-zero value.
///
/// # Safety
/// The implementing type must be `#[repr(C)]`, contain only integers, floats and arrays of
/// them (so that the all-zero bit pattern is a valid value), and have no implicit padding.
pub unsafe trait Message: Copy + ZeroCopySend + core::fmt::Debug + 'static {
    /// The message's header.
    fn header(&self) -> &Header;
    /// The message's header, to be filled by the writer.
    fn header_mut(&mut self) -> &mut Header;
    /// The all-zero message: sequence 0, "never written".
    fn zeroed() -> Self {
        // SAFETY: the trait's contract guarantees all-zero is a valid value.
        unsafe { core::mem::zeroed() }
    }
    /// The message's bytes (defined: the type has no padding).
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: `Self` has no padding and only plain-data fields (trait contract).
        unsafe { core::slice::from_raw_parts(self as *const Self as *const u8, core::mem::size_of::<Self>()) }
    }
}

/// Declares types as messages: their [`Message`] impl (header access) and a `Default` that is
/// the all-zero, never-written message. Each type must start with a `header: Header` field and
/// satisfy [`Message`]'s safety contract; its crate tests that the layout has no padding.
#[macro_export]
macro_rules! message {
    ($($t:ty),* $(,)?) => {$(
        // SAFETY: each listed type is repr(C), plain data, and padding-free (checked by the
        // layout tests of the crate that declares it).
        unsafe impl $crate::msg::Message for $t {
            fn header(&self) -> &$crate::msg::Header { &self.header }
            fn header_mut(&mut self) -> &mut $crate::msg::Header { &mut self.header }
        }
        impl Default for $t {
            fn default() -> Self { <$t as $crate::msg::Message>::zeroed() }
        }
    )*};
}

/// FNV-1a 64-bit hash.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_known_vectors() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(fnv1a(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn a_stamp_fills_the_whole_header() {
        let mut h = Header {
            reserved: 7,
            ..Header::default()
        };
        h.stamp(3, 40, 5);
        assert_eq!(
            h,
            Header {
                seq: 3,
                stamp_ns: 40,
                source: 5,
                reserved: 0
            }
        );
        assert_eq!(core::mem::size_of::<Header>(), 8 + 8 + 4 + 4);
    }
}
