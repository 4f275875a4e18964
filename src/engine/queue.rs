//! Event queues with one key per leaf (each disk holds only its next event, plus one leaf
//! for the system events). The default is a complete tournament tree (Marin, Risso &
//! Cordero, J. Comput. Phys. 109, 306 (1993)), 4-ary here (see [`Tree`]): update-key and
//! find-min in O(log N) with no stale entries. The alternative, a binary heap with lazy deletion,
//! exists so the benchmark can measure the choice.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum QueueKind {
    Tree,
    Heap,
}

impl std::str::FromStr for QueueKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "tree" => Ok(QueueKind::Tree),
            "heap" => Ok(QueueKind::Heap),
            o => Err(format!("unknown queue `{o}` (tree, heap)")),
        }
    }
}

/// A 4-ary tournament tree: half the levels of a binary one. Every node holds the
/// smallest key below it and the leaf that holds it, so the minimum is read at the root
/// in O(1); a sibling group (four keys, four leaves) fills one 64-byte cache line, so a
/// level of an update costs one line and three compares.
///
/// (Keeping keys only and finding the winner by walking down at pop saved 7% of the
/// instructions at N = 10³ but cost 30–45% at N = 10⁶, where the walk is ten dependent
/// cache misses per event: measured side by side, reference/benchmarks.md.)
pub struct Tree {
    /// Position of the first leaf; leaf l sits at `first + l`.
    first: usize,
    /// Node p is lane p % 4 of group p / 4. The root is at position 3; the children of
    /// position p are 4(p − 2) … 4(p − 2) + 3, so every sibling group is one `Group`.
    groups: Vec<Group>,
}

#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Group {
    key: [f64; 4],
    leaf: [u32; 4],
}

const ROOT: usize = 3;
/// Trees of at least this many groups (2 MiB, a core's share of L2) prefetch the
/// lowest `PREFETCH_LEVELS` levels of an update's path (16, 4 and 1 MiB at N = 10⁶).
const PREFETCH_GROUPS: usize = 1 << 15;
const PREFETCH_LEVELS: usize = 3;

impl Tree {
    fn new(n: usize) -> Self {
        let mut m = 4;
        while m < n {
            m *= 4;
        }
        assert!(m <= u32::MAX as usize, "queue of {n} leaves");
        // (m − 1)/3 internal nodes after the three unused slots.
        let first = ROOT + (m - 1) / 3;
        let len = first + m;
        let mut groups = super::mem::big_vec(
            len / 4,
            Group {
                key: [f64::INFINITY; 4],
                leaf: [0; 4],
            },
        );
        for q in first..len {
            groups[q / 4].leaf[q % 4] = (q - first) as u32;
        }
        // All keys equal: every node's winner is the first leaf below it.
        for p in (ROOT..first).rev() {
            groups[p / 4].leaf[p % 4] = groups[p - 2].leaf[0];
        }
        Tree { first, groups }
    }
    #[inline]
    fn set(&mut self, leaf: usize, key: f64) {
        let mut q = self.first + leaf;
        assert!(q / 4 < self.groups.len());
        // SAFETY: q / 4 < groups.len() (checked above), and parents have smaller
        // positions, down to ROOT.
        unsafe {
            self.groups.get_unchecked_mut(q / 4).key[q % 4] = key;
            while q > ROOT {
                let g = self.groups.get_unchecked(q / 4);
                // One scalar load per key. The lane written one level down is in this
                // group; a vector load spanning it cannot take its value from the store
                // buffer and waits for the store to retire (built for AVX2, LLVM paired
                // the keys so, and fig1b ran at 1.9 M coll/s against 2.8).
                let k: [f64; 4] = std::array::from_fn(|m| std::ptr::read_volatile(&g.key[m]));
                let l = &g.leaf;
                // The first of equal keys wins (`<`, not `<=`), so among equal keys the
                // lowest leaf wins: a deterministic order.
                let (a, al) = if k[1] < k[0] {
                    (k[1], l[1])
                } else {
                    (k[0], l[0])
                };
                let (b, bl) = if k[3] < k[2] {
                    (k[3], l[3])
                } else {
                    (k[2], l[2])
                };
                let (w, wl) = if b < a { (b, bl) } else { (a, al) };
                q = q / 4 + 2;
                let p = self.groups.get_unchecked_mut(q / 4);
                let lane = q % 4;
                // Same winner with the same key bits: nothing above can change.
                if p.key[lane].to_bits() == w.to_bits() && p.leaf[lane] == wl {
                    break;
                }
                p.key[lane] = w;
                p.leaf[lane] = wl;
            }
        }
    }
    /// Start loading the lowest levels of leaf's path, which a large tree keeps out of
    /// the caches, so the update after the event's predictions finds them there.
    #[inline]
    fn prefetch(&self, leaf: usize) {
        if self.groups.len() < PREFETCH_GROUPS {
            return;
        }
        let mut q = self.first + leaf;
        for _ in 0..PREFETCH_LEVELS {
            super::mem::prefetch(self.groups.as_ptr().wrapping_add(q / 4));
            q = q / 4 + 2;
        }
    }
    #[inline]
    fn min(&self) -> (usize, f64) {
        let g = &self.groups[ROOT / 4];
        (g.leaf[ROOT % 4] as usize, g.key[ROOT % 4])
    }
}

#[derive(PartialEq)]
struct HeapEntry {
    t: f64,
    leaf: u32,
    gen: u32,
}
impl Eq for HeapEntry {}
impl PartialOrd for HeapEntry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for HeapEntry {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on (t, leaf).
        o.t.total_cmp(&self.t).then(o.leaf.cmp(&self.leaf))
    }
}

pub struct Heap {
    heap: BinaryHeap<HeapEntry>,
    gen: Vec<u32>,
    keys: Vec<f64>,
}

impl Heap {
    fn new(n: usize) -> Self {
        Heap {
            heap: BinaryHeap::with_capacity(4 * n),
            gen: super::mem::big_vec(n, 0),
            keys: super::mem::big_vec(n, f64::INFINITY),
        }
    }
    #[inline]
    fn set(&mut self, leaf: usize, key: f64) {
        self.gen[leaf] = self.gen[leaf].wrapping_add(1);
        self.keys[leaf] = key;
        if key.is_finite() {
            self.heap.push(HeapEntry {
                t: key,
                leaf: leaf as u32,
                gen: self.gen[leaf],
            });
        }
        // Rebuild when stale entries dominate, so memory stays O(N).
        if self.heap.len() > 8 * self.gen.len() + 64 {
            let live: Vec<HeapEntry> = self
                .heap
                .drain()
                .filter(|e| e.gen == self.gen[e.leaf as usize])
                .collect();
            self.heap = live.into();
        }
    }
    #[inline]
    fn min(&mut self) -> (usize, f64) {
        while let Some(e) = self.heap.peek() {
            if e.gen == self.gen[e.leaf as usize] {
                return (e.leaf as usize, e.t);
            }
            self.heap.pop();
        }
        (0, f64::INFINITY)
    }
}

/// The queue chosen at set-up. The match per call is perfectly predicted.
pub enum Queue {
    Tree(Tree),
    Heap(Heap),
}

impl Queue {
    pub fn new(kind: QueueKind, n: usize) -> Self {
        match kind {
            QueueKind::Tree => Queue::Tree(Tree::new(n)),
            QueueKind::Heap => Queue::Heap(Heap::new(n)),
        }
    }
    #[inline]
    pub fn set(&mut self, leaf: usize, key: f64) {
        match self {
            Queue::Tree(q) => q.set(leaf, key),
            Queue::Heap(q) => q.set(leaf, key),
        }
    }
    /// Hint that `leaf` will be set soon (the tree loads its path; the heap needs none).
    #[inline]
    pub fn prefetch(&self, leaf: usize) {
        if let Queue::Tree(q) = self {
            q.prefetch(leaf);
        }
    }
    #[inline]
    pub fn min(&mut self) -> (usize, f64) {
        match self {
            Queue::Tree(q) => q.min(),
            Queue::Heap(q) => q.min(),
        }
    }
    pub fn bytes(&self) -> usize {
        match self {
            Queue::Tree(q) => q.groups.capacity() * std::mem::size_of::<Group>(),
            Queue::Heap(q) => q.heap.capacity() * 16 + q.gen.capacity() * 4 + q.keys.capacity() * 8,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn queues_agree_with_a_scan() {
        for n in [1, 4, 5, 37, 300] {
            agree_with_a_scan(n);
        }
    }

    fn agree_with_a_scan(n: usize) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3 + n as u64);
        let mut keys = vec![f64::INFINITY; n];
        let mut t = Queue::new(QueueKind::Tree, n);
        let mut h = Queue::new(QueueKind::Heap, n);
        for _ in 0..20000 {
            let l = rng.gen_range(0..n);
            // Coarse keys, so that ties are common: the lowest leaf must win them.
            let k = if rng.gen_bool(0.05) {
                f64::INFINITY
            } else {
                rng.gen_range(0..50) as f64
            };
            keys[l] = k;
            t.set(l, k);
            h.set(l, k);
            let best = keys.iter().cloned().fold(f64::INFINITY, f64::min);
            let first = keys.iter().position(|&x| x == best).unwrap();
            let (tl, tk) = t.min();
            assert_eq!(tk, best);
            if best.is_finite() {
                assert_eq!(tl, first, "tree: lowest leaf of the smallest key");
            }
            assert_eq!(h.min().1, best);
        }
    }
}
