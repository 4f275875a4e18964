//! Event queues with one key per leaf (each disk holds only its next event, plus one leaf
//! for the system events). The default is a complete binary tournament tree (Marin,
//! Risso & Cordero, J. Comput. Phys. 109, 306 (1993)): update-key and find-min in
//! O(log N) with no stale entries. The alternative, a binary heap with lazy deletion,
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

/// A 4-ary tournament tree of keys: half the levels of a binary one, and the four keys
/// of a sibling group are adjacent, so a level costs one cache line and three `min`s.
pub struct Tree {
    /// Position of the first leaf; leaf l sits at `first + l`.
    first: usize,
    /// Each node holds the smallest key below it. The root is at position 3; the children
    /// of position p are 4(p − 2) … 4(p − 2) + 3, so every sibling group starts at a
    /// multiple of 4. Only keys are stored: the winning leaf is found at pop time by
    /// walking down towards the child that holds the root key.
    key: Vec<f64>,
}

const ROOT: usize = 3;

#[inline(always)]
fn min2(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

impl Tree {
    fn new(n: usize) -> Self {
        let mut m = 4;
        while m < n {
            m *= 4;
        }
        // (m − 1)/3 internal nodes after the three unused slots.
        let first = ROOT + (m - 1) / 3;
        Tree {
            first,
            key: vec![f64::INFINITY; first + m],
        }
    }
    #[inline]
    fn set(&mut self, leaf: usize, key: f64) {
        let mut q = self.first + leaf;
        assert!(q < self.key.len());
        // SAFETY: q < key.len() (checked above); a sibling group lies within the level of
        // q, and parents have smaller positions, down to ROOT.
        unsafe {
            *self.key.get_unchecked_mut(q) = key;
            while q > ROOT {
                let g = q & !3;
                let k = self.key.get_unchecked(g..g + 4);
                let w = min2(min2(k[0], k[1]), min2(k[2], k[3]));
                q = q / 4 + 2;
                let p = self.key.get_unchecked_mut(q);
                // Same minimum here: nothing above can change. Keys are compared as bits
                // (here and in `min`), so a parent always holds the exact bits of a child.
                if p.to_bits() == w.to_bits() {
                    break;
                }
                *p = w;
            }
        }
    }
    #[inline]
    fn min(&self) -> (usize, f64) {
        let top = self.key[ROOT];
        let tb = top.to_bits();
        let mut p = ROOT;
        // First child holding the root key, so among equal keys the lowest leaf wins: a
        // deterministic order.
        while p < self.first {
            let g = 4 * (p - 2);
            debug_assert!(g + 4 <= self.key.len());
            // SAFETY: p < first is an internal node, whose children lie below key.len().
            let k = unsafe { self.key.get_unchecked(g..g + 4) };
            let (n0, n1, n2) = (
                k[0].to_bits() != tb,
                k[1].to_bits() != tb,
                k[2].to_bits() != tb,
            );
            p = g + n0 as usize + (n0 & n1) as usize + (n0 & n1 & n2) as usize;
        }
        (p - self.first, top)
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
            gen: vec![0; n],
            keys: vec![f64::INFINITY; n],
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
    #[inline]
    pub fn min(&mut self) -> (usize, f64) {
        match self {
            Queue::Tree(q) => q.min(),
            Queue::Heap(q) => q.min(),
        }
    }
    pub fn bytes(&self) -> usize {
        match self {
            Queue::Tree(q) => q.key.capacity() * 8,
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
        let n = 37;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut keys = vec![f64::INFINITY; n];
        let mut t = Queue::new(QueueKind::Tree, n);
        let mut h = Queue::new(QueueKind::Heap, n);
        for _ in 0..20000 {
            let l = rng.gen_range(0..n);
            let k = if rng.gen_bool(0.05) {
                f64::INFINITY
            } else {
                rng.gen::<f64>()
            };
            keys[l] = k;
            t.set(l, k);
            h.set(l, k);
            let best = keys.iter().cloned().fold(f64::INFINITY, f64::min);
            assert_eq!(t.min().1, best);
            assert_eq!(h.min().1, best);
        }
    }
}
