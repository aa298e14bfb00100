//! A monotone priority queue (a radix heap, Ahuja et al. 1990) for searches whose popped
//! keys never decrease, as a Dijkstra or an A* with a consistent heuristic: pushes are O(1)
//! and each item moves down at most 32 buckets over its life, against a binary heap's
//! O(log n) per push and pop.

/// Items (`u32`) keyed by `u32`; a key pushed below the last popped one is raised to it.
pub struct RadixHeap {
    /// Bucket 0 holds items keyed exactly `last`; bucket `i > 0` those whose key differs from
    /// `last` first at bit `i - 1` (counted from the least significant).
    buckets: [Vec<(u32, u32)>; 33],
    /// Bit `i` set: bucket `i` is not empty.
    occupied: u64,
    last: u32,
    len: usize,
}

fn bucket(key: u32, last: u32) -> usize {
    (32 - (key ^ last).leading_zeros()) as usize
}

impl RadixHeap {
    /// An empty heap whose buckets each hold `capacity` items before growing (they keep
    /// what they grew to).
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            buckets: std::array::from_fn(|_| Vec::with_capacity(capacity)),
            occupied: 0,
            last: 0,
            len: 0,
        }
    }

    /// Empties the heap (capacity kept); the next keys may start anywhere.
    pub fn clear(&mut self) {
        for b in &mut self.buckets {
            b.clear();
        }
        self.occupied = 0;
        self.last = 0;
        self.len = 0;
    }

    /// The last popped key (0 before the first pop): no queued item has a smaller one.
    pub fn last_popped(&self) -> u32 {
        self.last
    }

    /// How many items are queued.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no item is queued.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Queues `item` with `key` (raised to the last popped key if below it).
    #[inline]
    pub fn push(&mut self, key: u32, item: u32) {
        let key = key.max(self.last);
        let b = bucket(key, self.last);
        self.buckets[b].push((key, item));
        self.occupied |= 1 << b;
        self.len += 1;
    }

    /// The item with the smallest key, and the key.
    pub fn pop(&mut self) -> Option<(u32, u32)> {
        if self.occupied & 1 == 0 {
            if self.occupied == 0 {
                return None;
            }
            let i = self.occupied.trailing_zeros() as usize;
            let last = self.buckets[i].iter().map(|&(k, _)| k).min()?;
            self.last = last;
            let moved = std::mem::take(&mut self.buckets[i]);
            for &(k, v) in &moved {
                let b = bucket(k, last);
                self.buckets[b].push((k, v));
                self.occupied |= 1 << b;
            }
            // Give the emptied bucket its storage back, so the heap does not allocate again.
            self.buckets[i] = moved;
            self.buckets[i].clear();
            self.occupied &= !(1 << i);
        }
        self.len -= 1;
        let popped = self.buckets[0].pop();
        if self.buckets[0].is_empty() {
            self.occupied &= !1;
        }
        popped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_key_order_as_a_sort_does() {
        // A Dijkstra-like sequence: each pushed key at least the last popped one.
        let mut heap = RadixHeap::with_capacity(16);
        let mut state = 12345u64;
        let mut rand = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut reference = std::collections::BinaryHeap::new();
        let mut last = 0u32;
        for round in 0..20_000u32 {
            if rand() % 3 != 0 || heap.is_empty() {
                let key = last + (rand() % 5000) as u32;
                heap.push(key, round);
                reference.push(std::cmp::Reverse(key));
            } else {
                let (k, _) = heap.pop().unwrap();
                let std::cmp::Reverse(want) = reference.pop().unwrap();
                assert_eq!(k, want);
                assert!(k >= last);
                last = k;
            }
            assert_eq!(heap.len(), reference.len());
        }
        while let Some((k, _)) = heap.pop() {
            let std::cmp::Reverse(want) = reference.pop().unwrap();
            assert_eq!(k, want);
        }
        assert!(reference.is_empty());
    }

    #[test]
    fn a_key_below_the_last_popped_is_raised_to_it() {
        let mut heap = RadixHeap::with_capacity(4);
        heap.push(10, 1);
        heap.push(20, 2);
        assert_eq!(heap.pop(), Some((10, 1)));
        heap.push(5, 3);
        assert_eq!(heap.pop(), Some((10, 3)));
        assert_eq!(heap.pop(), Some((20, 2)));
        assert_eq!(heap.pop(), None);
    }
}
