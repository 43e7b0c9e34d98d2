//! A 4-ary implicit min-heap for the planners' priority queues.
//!
//! Same contract as `std::collections::BinaryHeap<Reverse<T>>`: `pop` returns the smallest item.
//! With a total order on distinct items (Dijkstra packs `(cost bits, index)` into one `u128`,
//! see [`pack`]), the pop sequence is a function of the pushed items alone, so swapping heaps
//! does not change a search's tie-breaking.
//!
//! Why 4-ary: a pop sifts a hole down `log4 n` levels instead of `log2 n` (bottom-up: the hole
//! goes to a leaf along the smaller children without comparing against the moved item, which
//! then sifts up, usually not at all), each level reading four adjacent children. What it buys
//! depends on the item size. Measured on the `baselines` bench's 8-connected surface Dijkstra
//! (2.15 M pushes and pops, a queue of about 3 000 items; two-core machine shared with a
//! compiling session, so only same-sitting ratios mean anything):
//!
//! - 16-byte `u128` items ([`pack`]): no faster than `BinaryHeap<Reverse<u128>>` (three
//!   interleaved runs of each, 148–260 ms against 148–255 ms for the whole plan);
//! - 8-byte `u64` items (distance bits truncated to make room for the index; an exact search
//!   on such coarse keys must keep popping until the queue is past the goal's key, see commit
//!   484bc59): 135–148 ms against 178–213 ms for `u128` items in the same sitting.
//!
//! So prefer 8-byte items where the key allows it. The grid Dijkstra itself now uses a bucket
//! queue and keeps this heap, with exact `u128` items, as its fallback.

/// Packs a non-negative, non-NaN `f64` key and a `u32` payload into one `u128` whose integer
/// order is `(key, payload)` lexicographic, exactly: the bit pattern of a non-negative IEEE 754
/// double orders like the value.
#[inline]
pub(crate) fn pack(key: f64, payload: u32) -> u128 {
    debug_assert!(key >= 0.0, "pack needs a non-negative key, got {key}");
    (u128::from(key.to_bits()) << 32) | u128::from(payload)
}

/// Inverse of [`pack`].
#[inline]
pub(crate) fn unpack(item: u128) -> (f64, u32) {
    (f64::from_bits((item >> 32) as u64), item as u32)
}

/// A min-heap with four children per node, stored implicitly in one `Vec`.
#[derive(Debug, Clone, Default)]
pub(crate) struct QuadHeap<T> {
    items: Vec<T>,
}

impl<T: Copy + Ord> QuadHeap<T> {
    /// An empty heap with room for `cap` items.
    pub(crate) fn with_capacity(cap: usize) -> Self {
        Self {
            items: Vec::with_capacity(cap),
        }
    }

    /// The items, in heap order (not sorted).
    pub(crate) fn into_items(self) -> Vec<T> {
        self.items
    }

    /// Number of items.
    #[cfg(test)] // the searches only push and pop; the tests inspect
    pub(crate) fn len(&self) -> usize {
        self.items.len()
    }

    /// True when the heap holds no item.
    #[cfg(test)]
    pub(crate) fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The smallest item, without removing it.
    #[cfg(test)]
    pub(crate) fn peek(&self) -> Option<T> {
        self.items.first().copied()
    }

    /// Removes every item, keeping the allocation.
    #[cfg(test)]
    pub(crate) fn clear(&mut self) {
        self.items.clear();
    }

    /// Adds an item.
    #[inline]
    pub(crate) fn push(&mut self, item: T) {
        let mut i = self.items.len();
        self.items.push(item);
        while i > 0 {
            let p = (i - 1) / 4;
            let parent = self.items[p];
            if item >= parent {
                break;
            }
            self.items[i] = parent;
            i = p;
        }
        self.items[i] = item;
    }

    /// Removes and returns the smallest item.
    #[inline]
    pub(crate) fn pop(&mut self) -> Option<T> {
        let last = self.items.pop()?;
        let n = self.items.len();
        if n == 0 {
            return Some(last);
        }
        let top = self.items[0];
        // Bottom-up (Floyd): move the hole at the root down to a leaf along the smaller
        // children without comparing against `last` (no unpredictable exit branch), then sift
        // `last` up from there; it is usually a large key, so that takes a level or none.
        let mut i = 0;
        loop {
            let c = 4 * i + 1;
            if c + 4 <= n {
                let kids = &self.items[c..c + 4];
                let (m01, v01) = if kids[1] < kids[0] {
                    (1, kids[1])
                } else {
                    (0, kids[0])
                };
                let (m23, v23) = if kids[3] < kids[2] {
                    (3, kids[3])
                } else {
                    (2, kids[2])
                };
                let (m, v) = if v23 < v01 { (m23, v23) } else { (m01, v01) };
                self.items[i] = v;
                i = c + m;
            } else {
                if c < n {
                    let mut m = c;
                    for k in c + 1..n {
                        if self.items[k] < self.items[m] {
                            m = k;
                        }
                    }
                    self.items[i] = self.items[m];
                    i = m;
                }
                break;
            }
        }
        while i > 0 {
            let p = (i - 1) / 4;
            let parent = self.items[p];
            if last >= parent {
                break;
            }
            self.items[i] = parent;
            i = p;
        }
        self.items[i] = last;
        Some(top)
    }
}

#[cfg(test)]
mod tests {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn pops_in_order_like_binary_heap_under_random_interleaving() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for round in 0..50 {
            let mut ours = QuadHeap::with_capacity(4);
            let mut std_heap = BinaryHeap::new();
            // Few distinct keys in some rounds, so ties (broken by payload) are exercised.
            let key_range = if round % 2 == 0 { 8u64 } else { 1 << 40 };
            for _ in 0..2000 {
                if rng.random_range(0..3) < 2 {
                    let x = (rng.random_range(0..key_range), rng.random_range(0..100u32));
                    ours.push(x);
                    std_heap.push(Reverse(x));
                } else {
                    assert_eq!(ours.pop(), std_heap.pop().map(|r| r.0));
                }
                assert_eq!(ours.len(), std_heap.len());
                assert_eq!(ours.peek(), std_heap.peek().map(|r| r.0));
            }
            while let Some(Reverse(x)) = std_heap.pop() {
                assert_eq!(ours.pop(), Some(x));
            }
            assert!(ours.is_empty() && ours.pop().is_none());
        }
    }

    #[test]
    fn packed_keys_order_like_key_then_payload() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut items: Vec<(f64, u32)> = (0..5000)
            .map(|i| {
                let k = match i % 4 {
                    0 => 0.0,
                    1 => rng.random_range(0.0..1e-300),
                    2 => f64::from(rng.random_range(0..10u32)),
                    _ => rng.random_range(0.0..1e9),
                };
                (k, rng.random_range(0..u32::MAX))
            })
            .collect();
        items.push((f64::INFINITY, 3));
        let mut heap = QuadHeap::with_capacity(items.len());
        for &(k, p) in &items {
            heap.push(pack(k, p));
            assert_eq!(unpack(pack(k, p)), (k, p));
        }
        items.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for &want in &items {
            assert_eq!(heap.pop().map(unpack), Some(want));
        }
        heap.push(pack(1.0, 1));
        heap.clear();
        assert!(heap.is_empty());
    }
}
