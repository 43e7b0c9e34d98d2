//! Monotone priority queues for the planners' Dijkstra searches (grid baselines, the Hybrid A*
//! cost-to-go and its altitude guide): Dial's bucket queue, exact when the buckets are
//! narrower than the cheapest edge, and an exact 4-ary heap as the fallback. Both skip stale
//! entries against the caller's distance array, so a search settles the same labels with
//! either.

use super::heap::{QuadHeap, pack, unpack};

/// A monotone priority queue of cells keyed by their distance.
pub(crate) trait Frontier {
    /// Queues cell `v` at distance `d` (≥ every distance popped so far).
    fn push(&mut self, d: f64, v: usize);
    /// The next cell whose queue entry is still current (its distance has not been lowered
    /// since, up to the queue's resolution); `None` when the queue is empty.
    fn pop(&mut self, dist: &[f64]) -> Option<usize> {
        self.pop_by(|u| dist[u])
    }
    /// Like [`Frontier::pop`] with the current distance of cell `u` given by `key(u)` instead
    /// of an array (a caller that can recompute the key exactly need not store it).
    fn pop_by(&mut self, key: impl Fn(usize) -> f64) -> Option<usize>;
}

/// The exact queue: a 4-ary heap on `(distance bits, cell)` packed in a `u128`; stale entries
/// (the cell's distance has been lowered since) are skipped when popped.
pub(crate) struct ExactHeap(QuadHeap<u128>);

impl ExactHeap {
    /// An empty heap.
    pub(crate) fn new() -> Self {
        Self(QuadHeap::with_capacity(1 << 12))
    }
}

impl Frontier for ExactHeap {
    #[inline]
    fn push(&mut self, d: f64, v: usize) {
        self.0.push(pack(d, v as u32));
    }
    #[inline]
    fn pop_by(&mut self, key: impl Fn(usize) -> f64) -> Option<usize> {
        loop {
            let (d, u) = unpack(self.0.pop()?);
            if d == key(u as usize) {
                return Some(u as usize);
            }
        }
    }
}

/// Dial's bucket queue with buckets narrower than the cheapest edge (Dinitz 1978): cells whose
/// distances share a bucket cannot improve one another, so a bucket's cells are settled in any
/// order (here last in, first out) and the result is still exact. A ring of `2^k` buckets
/// covers every live distance, which lies within the most expensive edge of the current one.
pub(crate) struct Buckets {
    ring: Vec<Vec<u32>>,
    /// Ring size minus one.
    mask: u64,
    /// `1 / bucket width`.
    inv_width: f64,
    /// Absolute number of the bucket being emptied.
    current: u64,
    len: usize,
}

impl Buckets {
    /// Largest ring accepted, in buckets.
    const MAX_RING: usize = 1 << 16;

    /// A queue for edges costing between `min_cost` and `max_cost` (both bounds valid in
    /// floating point) on a graph of `n` cells; `None` when the ring would be too large or the
    /// rounding of distances could reach the margin between bucket width and cheapest edge.
    pub(crate) fn new(min_cost: f64, max_cost: f64, n: usize) -> Option<Self> {
        if !(min_cost > 0.0 && max_cost.is_finite() && max_cost >= min_cost) {
            return None;
        }
        // An eighth of the cheapest edge. Half would do (the other half absorbs rounding, which
        // must stay far below it even at the largest possible distance: every cell on one path,
        // each edge maximal), but narrower buckets keep the pops closer to distance order, so
        // fewer labels are lowered twice: on the bench's 16-connected surface search, 2.29 M
        // instead of 2.50 M pushes and 3 % fewer instructions.
        let width = min_cost / 8.0;
        let d_max = (n as f64 + 1.0) * max_cost;
        if 8.0 * d_max * f64::EPSILON > width {
            return None;
        }
        let span = (max_cost / width).ceil() + 3.0;
        if span > Self::MAX_RING as f64 {
            return None;
        }
        let size = (span as usize).next_power_of_two();
        Some(Self {
            ring: vec![Vec::new(); size],
            mask: size as u64 - 1,
            inv_width: 1.0 / width,
            current: 0,
            len: 0,
        })
    }

    #[inline]
    fn bucket(&self, d: f64) -> u64 {
        (d * self.inv_width) as u64
    }
}

impl Frontier for Buckets {
    #[inline]
    fn push(&mut self, d: f64, v: usize) {
        let b = self.bucket(d);
        debug_assert!(b >= self.current && b - self.current <= self.mask);
        self.ring[(b & self.mask) as usize].push(v as u32);
        self.len += 1;
    }
    #[inline]
    fn pop_by(&mut self, key: impl Fn(usize) -> f64) -> Option<usize> {
        while self.len > 0 {
            let slot = (self.current & self.mask) as usize;
            match self.ring[slot].pop() {
                Some(u) => {
                    self.len -= 1;
                    // Stale when the cell has moved to an earlier bucket since.
                    if self.bucket(key(u as usize)) == self.current {
                        return Some(u as usize);
                    }
                }
                None => self.current += 1,
            }
        }
        None
    }
}

/// The bucket queue when [`Buckets::new`] accepts the edge costs, else the exact heap.
pub(crate) enum AnyQueue {
    /// Dial's buckets.
    Buckets(Buckets),
    /// The 4-ary heap.
    Heap(ExactHeap),
}

impl AnyQueue {
    /// A queue for edges costing between `min_cost` and `max_cost` on a graph of `n` nodes.
    pub(crate) fn new(min_cost: f64, max_cost: f64, n: usize) -> Self {
        match Buckets::new(min_cost, max_cost, n) {
            Some(b) => Self::Buckets(b),
            None => Self::Heap(ExactHeap::new()),
        }
    }

    /// Turns the queue into the exact heap holding every queued cell at `key(cell)` (a cell
    /// queued more than once, stale entries included, is queued again at its current key as
    /// often; the caller skips settled cells).
    pub(crate) fn requeue_exact(&mut self, key: impl Fn(usize) -> f64) {
        let cells: Vec<u32> = match self {
            Self::Buckets(b) => b.ring.iter_mut().flat_map(std::mem::take).collect(),
            Self::Heap(h) => std::mem::take(&mut h.0)
                .into_items()
                .into_iter()
                .map(|e| unpack(e).1)
                .collect(),
        };
        let mut heap = ExactHeap::new();
        for u in cells {
            heap.push(key(u as usize), u as usize);
        }
        *self = Self::Heap(heap);
    }
}

impl Frontier for AnyQueue {
    #[inline]
    fn push(&mut self, d: f64, v: usize) {
        match self {
            Self::Buckets(b) => b.push(d, v),
            Self::Heap(h) => h.push(d, v),
        }
    }
    #[inline]
    fn pop_by(&mut self, key: impl Fn(usize) -> f64) -> Option<usize> {
        match self {
            Self::Buckets(b) => b.pop_by(key),
            Self::Heap(h) => h.pop_by(key),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// Dijkstra on a random graph with edge costs in [1, 7]: both queues give the labels of a
    /// binary-heap Dijkstra, bit for bit.
    #[test]
    fn labels_equal_a_binary_heap_dijkstra() {
        let n = 2000usize;
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let adj: Vec<Vec<(usize, f64)>> = (0..n)
            .map(|_| {
                (0..5)
                    .map(|_| (((rnd() * n as f64) as usize).min(n - 1), 1.0 + 6.0 * rnd()))
                    .collect()
            })
            .collect();
        let mut want = vec![f64::INFINITY; n];
        want[0] = 0.0;
        let mut h = BinaryHeap::new();
        h.push(Reverse((0f64.to_bits(), 0usize)));
        while let Some(Reverse((b, u))) = h.pop() {
            let d = f64::from_bits(b);
            if d > want[u] {
                continue;
            }
            for &(v, c) in &adj[u] {
                if d + c < want[v] {
                    want[v] = d + c;
                    h.push(Reverse(((d + c).to_bits(), v)));
                }
            }
        }
        for mut q in [AnyQueue::new(1.0, 7.0, n), AnyQueue::Heap(ExactHeap::new())] {
            let mut dist = vec![f64::INFINITY; n];
            dist[0] = 0.0;
            q.push(0.0, 0);
            while let Some(u) = q.pop(&dist) {
                for &(v, c) in &adj[u] {
                    if dist[u] + c < dist[v] {
                        dist[v] = dist[u] + c;
                        q.push(dist[v], v);
                    }
                }
            }
            assert_eq!(dist, want);
        }
        assert!(matches!(AnyQueue::new(1.0, 7.0, n), AnyQueue::Buckets(_)));
        assert!(matches!(AnyQueue::new(1e-6, 7.0, n), AnyQueue::Heap(_)));
    }
}
