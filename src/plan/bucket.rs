//! A circular bucket queue for Dijkstra searches whose edge costs lie in `[width, max_edge]`
//! (Dial 1969).
//!
//! Bucket `k` holds the entries with cost in `[k · width, (k + 1) · width)`. When every edge
//! costs at least `width`, an entry's label is final once its bucket is reached (no entry of
//! the same bucket can improve it), so a Dijkstra driven by this queue settles the same labels
//! as one driven by a binary heap, bit for bit, with O(1) pushes and pops. All pending costs lie
//! within `max_edge` of the current bucket, so `⌈max_edge / width⌉ + 1` buckets used as a
//! ring suffice. Stale entries (a node pushed again with a smaller cost) are the caller's to
//! skip, e.g. with a settled flag.

/// Ring of buckets of node indices.
#[derive(Debug)]
pub(crate) struct BucketQueue {
    inv_width: f64,
    ring: Vec<Vec<u32>>,
    /// Absolute index of the current bucket.
    cur: usize,
    len: usize,
}

/// Largest ring the queue accepts; beyond it callers should use a heap.
const MAX_BUCKETS: usize = 1 << 16;

impl BucketQueue {
    /// A queue for edge costs in `[width, max_edge]`; `None` when that needs more than
    /// 65 536 buckets (or the bounds are not finite and positive).
    pub(crate) fn new(width: f64, max_edge: f64) -> Option<Self> {
        if !(width.is_finite() && width > 0.0 && max_edge.is_finite() && max_edge >= width) {
            return None;
        }
        let n = (max_edge / width).ceil() as usize + 2;
        (n <= MAX_BUCKETS).then(|| Self {
            inv_width: 1.0 / width,
            ring: vec![Vec::new(); n],
            cur: 0,
            len: 0,
        })
    }

    /// Adds `item` with `cost`, which must be ≥ the cost of the last popped item and at most
    /// `max_edge` above it.
    #[inline]
    pub(crate) fn push(&mut self, cost: f64, item: u32) {
        let k = ((cost * self.inv_width) as usize).max(self.cur);
        let n = self.ring.len();
        debug_assert!(k - self.cur < n, "cost beyond the ring");
        self.ring[k % n].push(item);
        self.len += 1;
    }

    /// Removes an item of the lowest non-empty bucket.
    #[inline]
    pub(crate) fn pop(&mut self) -> Option<u32> {
        if self.len == 0 {
            return None;
        }
        let n = self.ring.len();
        loop {
            if let Some(i) = self.ring[self.cur % n].pop() {
                self.len -= 1;
                return Some(i);
            }
            self.cur += 1;
        }
    }
}

/// The queue of a Dijkstra with non-negative costs: buckets when the edge costs allow a ring of
/// reasonable size, else a binary heap. Either way the caller skips stale entries.
#[derive(Debug)]
pub(crate) enum DijkstraQueue {
    /// Dial's ring of buckets.
    Buckets(BucketQueue),
    /// Binary heap keyed by the bits of the (non-negative) cost.
    Heap(std::collections::BinaryHeap<std::cmp::Reverse<(u64, u32)>>),
}

impl DijkstraQueue {
    /// Buckets for edge costs in `[min_edge, max_edge]` when possible, else a heap.
    pub(crate) fn new(min_edge: f64, max_edge: f64) -> Self {
        match BucketQueue::new(min_edge * (1.0 - 1e-9), max_edge) {
            Some(b) => Self::Buckets(b),
            None => Self::Heap(std::collections::BinaryHeap::new()),
        }
    }

    /// Adds `item` at `cost` (≥ 0).
    #[inline]
    pub(crate) fn push(&mut self, cost: f64, item: u32) {
        match self {
            Self::Buckets(b) => b.push(cost, item),
            Self::Heap(h) => h.push(std::cmp::Reverse((cost.to_bits(), item))),
        }
    }

    /// Removes an item of (about, for buckets: within the bucket width of) the lowest cost.
    #[inline]
    pub(crate) fn pop(&mut self) -> Option<u32> {
        match self {
            Self::Buckets(b) => b.pop(),
            Self::Heap(h) => h.pop().map(|std::cmp::Reverse((_, i))| i),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// Dijkstra on a random graph with edge costs in [1, 7]: the bucket queue gives the same
    /// labels as a binary heap.
    #[test]
    fn dijkstra_labels_equal_a_heap_dijkstra() {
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
        let mut heap_d = vec![f64::INFINITY; n];
        heap_d[0] = 0.0;
        let mut h = BinaryHeap::new();
        h.push(Reverse((0f64.to_bits(), 0usize)));
        while let Some(Reverse((b, u))) = h.pop() {
            let d = f64::from_bits(b);
            if d > heap_d[u] {
                continue;
            }
            for &(v, c) in &adj[u] {
                if d + c < heap_d[v] {
                    heap_d[v] = d + c;
                    h.push(Reverse(((d + c).to_bits(), v)));
                }
            }
        }
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        let mut q = BucketQueue::new(1.0, 7.0).unwrap();
        dist[0] = 0.0;
        q.push(0.0, 0);
        while let Some(u) = q.pop() {
            let u = u as usize;
            if done[u] {
                continue;
            }
            done[u] = true;
            for &(v, c) in &adj[u] {
                if dist[u] + c < dist[v] {
                    dist[v] = dist[u] + c;
                    q.push(dist[v], v as u32);
                }
            }
        }
        assert_eq!(dist, heap_d);
    }

    #[test]
    fn refuses_rings_that_are_too_large_or_ill_formed() {
        assert!(BucketQueue::new(1e-9, 1.0).is_none());
        assert!(BucketQueue::new(0.0, 1.0).is_none());
        assert!(BucketQueue::new(1.0, f64::INFINITY).is_none());
        assert!(BucketQueue::new(1.0, 0.5).is_none());
        assert!(BucketQueue::new(1.0, 100.0).is_some());
    }
}
