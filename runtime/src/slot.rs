//! A latest-value slot between two threads of one process: one writer, any readers, no lock and
//! no allocation on either side. The value is `N` 64-bit words kept in atomics behind a
//! sequence counter (a seqlock): the writer makes the counter odd, stores the words, makes it
//! even; a reader copies the words and keeps them only if the counter was even and unchanged.
//! A reader never blocks the writer; a writer that keeps writing faster than a reader copies
//! could starve it, which a copy of a few words at 1 kHz never does ([`LatestSlot::read`] gives
//! up after a bounded number of tries and says so).
//!
//! What a hard loop hands to a helper thread (a DDS participant, say) and takes back.

use std::sync::atomic::{fence, AtomicU64, Ordering};

/// Tries of a read before it reports the slot busy.
const READ_TRIES: usize = 64;

/// A value of `N` words with its write count and time.
pub struct LatestSlot<const N: usize> {
    seq: AtomicU64,
    stamp_ns: AtomicU64,
    words: [AtomicU64; N],
}

/// What a read found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SlotRead<const N: usize> {
    /// Nothing written yet.
    Empty,
    /// The value, the time it was written (the writer's stamp, ns) and its write count (1 for
    /// the first).
    Value {
        /// The words.
        words: [u64; N],
        /// The writer's stamp.
        stamp_ns: u64,
        /// Writes so far, this one included.
        count: u64,
    },
    /// The writer was writing through every try.
    Busy,
}

impl<const N: usize> Default for LatestSlot<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> LatestSlot<N> {
    /// An empty slot.
    pub fn new() -> Self {
        Self {
            seq: AtomicU64::new(0),
            stamp_ns: AtomicU64::new(0),
            words: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }

    /// Stores `words` stamped `stamp_ns`. One writer at a time: a second concurrent writer
    /// would interleave its words with the first's (the slot's owner keeps the one writer).
    pub fn write(&self, words: &[u64; N], stamp_ns: u64) {
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s + 1, Ordering::Relaxed);
        fence(Ordering::Release);
        for (slot, w) in self.words.iter().zip(words) {
            slot.store(*w, Ordering::Relaxed);
        }
        self.stamp_ns.store(stamp_ns, Ordering::Relaxed);
        self.seq.store(s + 2, Ordering::Release);
    }

    /// The latest value.
    pub fn read(&self) -> SlotRead<N> {
        for _ in 0..READ_TRIES {
            let before = self.seq.load(Ordering::Acquire);
            if before == 0 {
                return SlotRead::Empty;
            }
            if before % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let words: [u64; N] = std::array::from_fn(|i| self.words[i].load(Ordering::Relaxed));
            let stamp_ns = self.stamp_ns.load(Ordering::Relaxed);
            fence(Ordering::Acquire);
            if self.seq.load(Ordering::Relaxed) == before {
                return SlotRead::Value {
                    words,
                    stamp_ns,
                    count: before / 2,
                };
            }
        }
        SlotRead::Busy
    }
}

/// `f64`s as a slot's words, and back.
pub fn f64_words<const N: usize>(v: &[f64; N]) -> [u64; N] {
    std::array::from_fn(|i| v[i].to_bits())
}

/// A slot's words as `f64`s.
pub fn words_f64<const N: usize>(w: &[u64; N]) -> [f64; N] {
    std::array::from_fn(|i| f64::from_bits(w[i]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_reader_sees_nothing_then_each_whole_value() {
        let slot = LatestSlot::<3>::new();
        assert_eq!(slot.read(), SlotRead::Empty);
        slot.write(&f64_words(&[1.0, 2.0, 3.0]), 10);
        let SlotRead::Value { words, stamp_ns, count } = slot.read() else {
            panic!()
        };
        assert_eq!((words_f64(&words), stamp_ns, count), ([1.0, 2.0, 3.0], 10, 1));
        slot.write(&f64_words(&[4.0, 5.0, 6.0]), 20);
        assert!(matches!(
            slot.read(),
            SlotRead::Value {
                count: 2,
                stamp_ns: 20,
                ..
            }
        ));
    }

    /// A writer storing values whose words all equal their count, a reader checking that
    /// every value it takes is whole (never the words of two writes) and never goes back.
    #[test]
    fn no_read_mixes_two_writes_under_contention() {
        let slot = Arc::new(LatestSlot::<8>::new());
        let writer = {
            let slot = slot.clone();
            std::thread::spawn(move || {
                for i in 1..=200_000u64 {
                    slot.write(&[i; 8], i);
                }
            })
        };
        let mut last = 0;
        let mut seen = 0;
        while !writer.is_finished() || seen == 0 {
            if let SlotRead::Value { words, stamp_ns, count } = slot.read() {
                assert!(words.iter().all(|w| *w == stamp_ns), "torn: {words:?} at {stamp_ns}");
                assert_eq!(count, stamp_ns);
                assert!(count >= last);
                last = count;
                seen += 1;
            }
        }
        writer.join().unwrap();
        assert!(matches!(slot.read(), SlotRead::Value { count: 200_000, .. }));
    }
}
