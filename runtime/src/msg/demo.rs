//! The messages of the runtime's demo processes (`moca demo-rt`, `moca demo-soft`) and of its
//! tests: a state whose every field derives from its sequence number, sealed by a checksum,
//! so that a torn read is detected.

use super::{fnv1a, Header, Message, ZeroCopySend};

/// The state the demo hard-real-time process publishes: every field derives from `seq`, and a
/// checksum covers them all, so a torn read is detected.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.DemoState.v1")]
pub struct DemoState {
    /// Message header.
    pub header: Header,
    /// Payload derived from the sequence number, see [`DemoState::fill`].
    pub values: [f64; 32],
    /// Sequence number of the last command the writer had received.
    pub last_command_seq: u64,
    /// FNV-1a over the sequence number and every byte between the header and this field
    /// (the writer stamps the rest of the header after the checksum is sealed).
    pub checksum: u64,
}

/// The command the demo soft-real-time process sends back.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.DemoCommand.v1")]
pub struct DemoCommand {
    /// Message header.
    pub header: Header,
    /// Sequence number of the state this command answers.
    pub state_seq: u64,
    /// A set-point for the demo loop.
    pub setpoint: f64,
}

impl DemoState {
    /// Fills the payload from the header's sequence number and seals it with the checksum.
    pub fn fill(&mut self) {
        let seq = self.header.seq;
        for (i, v) in self.values.iter_mut().enumerate() {
            *v = (seq as f64) * 0.5 + i as f64;
        }
        self.checksum = self.compute_checksum();
    }

    /// FNV-1a over the sequence number and the payload before the checksum.
    pub fn compute_checksum(&self) -> u64 {
        let bytes = self.as_bytes();
        let payload = &bytes[core::mem::size_of::<Header>()..bytes.len() - core::mem::size_of::<u64>()];
        let mut buf = [0u8; 8 + 32 * 8 + 8];
        buf[..8].copy_from_slice(&self.header.seq.to_le_bytes());
        buf[8..].copy_from_slice(payload);
        fnv1a(&buf)
    }

    /// True when the checksum matches and every value is the one `seq` implies.
    pub fn is_intact(&self) -> bool {
        let seq = self.header.seq as f64;
        self.checksum == self.compute_checksum()
            && self.values.iter().enumerate().all(|(i, &v)| v == seq * 0.5 + i as f64)
    }
}

crate::message!(DemoState, DemoCommand);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::size_of;

    #[test]
    fn layout_has_no_padding() {
        let h = size_of::<Header>();
        assert_eq!(size_of::<DemoState>(), h + 8 * 32 + 16);
        assert_eq!(size_of::<DemoCommand>(), h + 16);
    }

    #[test]
    fn demo_state_detects_a_torn_value() {
        let mut s = DemoState::default();
        s.header.seq = 42;
        s.fill();
        assert!(s.is_intact());
        let mut torn = s;
        torn.values[17] = 41.0 * 0.5 + 17.0; // one value from the previous message
        assert!(!torn.is_intact());
        let mut torn = s;
        torn.header.seq = 43;
        assert!(!torn.is_intact());
        let mut stamped = s;
        stamped.header.stamp_ns = 123;
        stamped.header.source = 9;
        assert!(stamped.is_intact(), "stamping the header after sealing keeps it intact");
        let mut torn = s;
        torn.last_command_seq = 5;
        assert!(!torn.is_intact());
    }
}
