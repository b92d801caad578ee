//! A sum tree with a min tree over the same leaves, in f64: O(log n) update, prefix-sum
//! search and minimum, for prioritized sampling (Schaul et al. 2016).
//!
//! The trees are 8-ary and share their layout: a node's 8 children keep their sums and their
//! minima side by side in 128 bytes, so a search or an update over a million leaves touches 7
//! such groups instead of the 2 × 20 nodes of two binary trees (at that size the deep levels
//! are not in cache, and the misses are the cost). A batch of searches walks down together,
//! prefetching, so that its misses overlap; a batch of updates recomputes each ancestor once.
//!
//! Internal nodes are recomputed from their children on every update (never adjusted by a
//! delta), so rounding does not accumulate; still, [`SumTree::repair_drift`] compares the root
//! with an exact (compensated) sum of the leaves and rebuilds the tree when they disagree, as
//! Reverb does, because a long-running server must not trust that invariant blindly.

/// Children per node (8: [`Group`]'s sums and minima are written out for 8).
const FANOUT: usize = 8;

/// The children of one node: their sums, then their minima; 128 bytes, aligned so that the
/// two cache lines are fetched as a pair.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(128))]
struct Group {
    sum: [f64; FANOUT],
    min: [f64; FANOUT],
}

impl Group {
    const EMPTY: Self = Self {
        sum: [0.0; FANOUT],
        min: [f64::INFINITY; FANOUT],
    };

    fn set(&mut self, lane: usize, value: f64) {
        self.sum[lane] = value;
        self.min[lane] = if value > 0.0 { value } else { f64::INFINITY };
    }

    /// The sum of the children, pairwise (three dependent additions rather than seven).
    fn total(&self) -> f64 {
        let s = &self.sum;
        ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))
    }

    /// The smallest child, pairwise.
    fn smallest(&self) -> f64 {
        let m = &self.min;
        (m[0].min(m[1]).min(m[2].min(m[3]))).min(m[4].min(m[5]).min(m[6].min(m[7])))
    }

    /// The child where the running sum passes `mass`, and the mass left inside it. Rounding
    /// can leave mass past the last child; then the last non-empty one, with all its mass
    /// (so that the walk ends on its last non-empty leaf).
    fn choose(&self, mut mass: f64) -> (usize, f64) {
        let mut last_non_empty = 0;
        for (c, &v) in self.sum.iter().enumerate() {
            if v > 0.0 {
                last_non_empty = c;
                if mass < v {
                    return (c, mass);
                }
                mass -= v;
            }
        }
        (last_non_empty, self.sum[last_non_empty])
    }
}

/// Leaves `0..capacity` with values ≥ 0; an empty leaf is 0 (and +∞ in the min tree).
#[derive(Debug, Clone, PartialEq)]
pub struct SumTree {
    /// Levels from the top down to the leaves. Level 0 is one group (its lane 0 is the root);
    /// the children of node n of level l are group n of level l + 1.
    levels: Vec<Vec<Group>>,
    /// The nodes of one level during [`SumTree::set_many`] (kept to avoid allocating).
    scratch: Vec<usize>,
}

impl SumTree {
    /// A tree of `capacity` empty leaves.
    pub fn new(capacity: usize) -> Self {
        // Groups per level, from the leaves up.
        let mut groups = vec![capacity.max(1).div_ceil(FANOUT)];
        while groups[0] > 1 {
            groups.insert(0, groups[0].div_ceil(FANOUT));
        }
        groups.insert(0, 1);
        Self {
            levels: groups.iter().map(|&n| vec![Group::EMPTY; n]).collect(),
            scratch: Vec::new(),
        }
    }

    /// Bytes the tree occupies.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Group>() * self.levels.iter().map(Vec::len).sum::<usize>()
    }

    fn leaf_level(&self) -> &[Group] {
        self.levels.last().map_or(&[], Vec::as_slice)
    }

    /// The value of leaf `i`.
    pub fn get(&self, i: usize) -> f64 {
        self.leaf_level()[i / FANOUT].sum[i % FANOUT]
    }

    /// Sets leaf `i` to `value` (0 empties it).
    pub fn set(&mut self, i: usize, value: f64) {
        self.set_many(&[(i, value)]);
    }

    /// Sets each leaf i to its value (0 empties it; of repeated leaves the last value holds),
    /// recomputing each ancestor once however many of the leaves lie below it.
    pub fn set_many(&mut self, leaves: &[(usize, f64)]) {
        let leaf = self.levels.len() - 1;
        self.scratch.clear();
        for &(i, value) in leaves {
            debug_assert!(value >= 0.0 && value.is_finite(), "priority {value}");
            self.levels[leaf][i / FANOUT].set(i % FANOUT, value);
            self.scratch.push(i);
        }
        let mut nodes = std::mem::take(&mut self.scratch);
        for level in (0..leaf).rev() {
            for n in &mut nodes {
                *n /= FANOUT;
            }
            nodes.sort_unstable();
            nodes.dedup();
            for &n in &nodes {
                self.recompute(level, n);
            }
        }
        self.scratch = nodes;
    }

    /// Recomputes node `node` of `level` from its children.
    fn recompute(&mut self, level: usize, node: usize) {
        let children = &self.levels[level + 1][node];
        let (total, smallest) = (children.total(), children.smallest());
        let parent = &mut self.levels[level][node / FANOUT];
        parent.sum[node % FANOUT] = total;
        parent.min[node % FANOUT] = smallest;
    }

    /// Sum of all leaves.
    pub fn total(&self) -> f64 {
        self.levels[0][0].sum[0]
    }

    /// Smallest non-empty leaf (+∞ when all are empty).
    pub fn min(&self) -> f64 {
        self.levels[0][0].min[0]
    }

    /// The leaf where the running sum passes `mass` ∈ [0, total): leaf i is found with
    /// probability value_i / total when `mass` is uniform.
    pub fn find(&self, mass: f64) -> usize {
        let mut leaf = [0];
        self.find_many(&mut [mass], &mut leaf);
        leaf[0]
    }

    /// [`SumTree::find`] for every mass at once (`masses` is used up): the walks go down
    /// level by level together, each prefetching its next group, so that the cache misses of
    /// the deep levels overlap instead of queuing one after the other.
    pub fn find_many(&self, masses: &mut [f64], leaves: &mut [usize]) {
        leaves.fill(0);
        for (depth, level) in self.levels.iter().enumerate().skip(1) {
            let below = self.levels.get(depth + 1);
            for (node, mass) in leaves.iter_mut().zip(masses.iter_mut()) {
                let (child, left) = level[*node].choose(*mass);
                *mass = left;
                *node = FANOUT * *node + child;
                if let Some(group) = below.and_then(|b| b.get(*node)) {
                    prefetch(group);
                }
            }
        }
    }

    /// Compares the root with the compensated sum of the leaves and rebuilds every internal
    /// node when they differ by more than `tolerance` (relative). Returns whether it rebuilt.
    pub fn repair_drift(&mut self, tolerance: f64) -> bool {
        let exact = neumaier_sum(self.leaf_level().iter().flat_map(|g| g.sum));
        let root = self.total();
        let scale = exact.abs().max(f64::MIN_POSITIVE);
        if (root - exact).abs() / scale <= tolerance {
            return false;
        }
        self.rebuild();
        true
    }

    /// Recomputes every internal node from the leaves.
    fn rebuild(&mut self) {
        for level in (0..self.levels.len() - 1).rev() {
            for node in 0..self.levels[level + 1].len() {
                self.recompute(level, node);
            }
        }
    }

    /// Overwrites the root, for tests of the drift guard.
    #[cfg(test)]
    fn perturb_root(&mut self, factor: f64) {
        self.levels[0][0].sum[0] *= factor;
    }
}

/// Asks the CPU to bring `value`'s cache lines in (a hint: it neither waits nor faults).
pub(crate) fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let start = std::ptr::from_ref(value).cast::<i8>();
        for offset in (0..std::mem::size_of::<T>()).step_by(64) {
            // SAFETY: prefetching is a hint that never faults, here on memory `value` owns;
            // SSE, which the instruction needs, is part of every x86_64 CPU.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(offset)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}

/// Neumaier's compensated sum.
fn neumaier_sum(values: impl Iterator<Item = f64>) -> f64 {
    let mut sum = 0.0;
    let mut compensation = 0.0;
    for v in values {
        let t = sum + v;
        if sum.abs() >= v.abs() {
            compensation += (sum - t) + v;
        } else {
            compensation += (v - t) + sum;
        }
        sum = t;
    }
    sum + compensation
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::seed::Rng;

    #[test]
    fn find_picks_leaves_in_proportion_to_their_values() {
        let mut tree = SumTree::new(5);
        for (i, v) in [1.0, 0.0, 3.0, 2.0, 4.0].into_iter().enumerate() {
            tree.set(i, v);
        }
        assert_eq!(tree.total(), 10.0);
        assert_eq!(tree.min(), 1.0);
        assert_eq!(tree.find(0.0), 0);
        assert_eq!(tree.find(0.999), 0);
        assert_eq!(tree.find(1.0), 2);
        assert_eq!(tree.find(3.999), 2);
        assert_eq!(tree.find(4.0), 3);
        assert_eq!(tree.find(6.0), 4);
        assert_eq!(tree.find(9.999_999), 4);
    }

    #[test]
    fn a_tree_of_several_levels_finds_every_leaf_by_its_prefix_sum() {
        // 700 leaves: 3 levels below the root; every leaf 1.0 except a few empty ones.
        let mut tree = SumTree::new(700);
        let mut prefix = Vec::new();
        let mut total = 0.0;
        for i in 0..700 {
            let v = if i % 97 == 5 { 0.0 } else { 1.0 };
            tree.set(i, v);
            prefix.push((total, v));
            total += v;
        }
        assert_eq!(tree.total(), total);
        for (i, &(start, v)) in prefix.iter().enumerate() {
            if v > 0.0 {
                assert_eq!(tree.find(start + 0.5), i);
            }
        }
        // Mass at the very end (rounding) lands on the last non-empty leaf.
        assert_eq!(tree.find(total * 1.0000001), 699);
    }

    #[test]
    fn updates_keep_sum_and_min() {
        let mut rng = Rng::new(1);
        let mut tree = SumTree::new(1000);
        let mut values = vec![0.0; 1000];
        for _ in 0..20_000 {
            let i = rng.below(1000) as usize;
            let v = if rng.chance(0.1) {
                0.0
            } else {
                rng.range(0.0, 5.0)
            };
            tree.set(i, v);
            values[i] = v;
        }
        let sum: f64 = values.iter().sum();
        assert!((tree.total() - sum).abs() < 1e-9 * sum);
        let min = values
            .iter()
            .copied()
            .filter(|&v| v > 0.0)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(tree.min(), min);
        assert!(!tree.repair_drift(1e-9), "no drift from recomputed nodes");
    }

    #[test]
    fn the_drift_guard_repairs_a_perturbed_tree() {
        let mut tree = SumTree::new(100);
        for i in 0..100 {
            tree.set(i, 1.0 + i as f64);
        }
        let total = tree.total();
        tree.perturb_root(1.0 + 1e-6);
        assert!(tree.repair_drift(1e-9));
        assert_eq!(tree.total(), total);
        assert!(!tree.repair_drift(1e-9));
    }

    #[test]
    fn batched_updates_and_searches_equal_one_at_a_time() {
        let mut rng = Rng::new(2);
        let mut one_by_one = SumTree::new(5000);
        let mut batched = one_by_one.clone();
        for _ in 0..50 {
            // Repeated leaves included: the last value of each must hold.
            let updates: Vec<(usize, f64)> = (0..64)
                .map(|_| (rng.below(300) as usize * 16, rng.range(0.0, 3.0)))
                .collect();
            for &(i, v) in &updates {
                one_by_one.set(i, v);
            }
            batched.set_many(&updates);
            assert_eq!(batched, one_by_one);
        }
        let total = batched.total();
        let mut masses: Vec<f64> = (0..64).map(|_| rng.range(0.0, total)).collect();
        let expected: Vec<usize> = masses.iter().map(|&m| batched.find(m)).collect();
        let mut leaves = vec![0; 64];
        batched.find_many(&mut masses, &mut leaves);
        assert_eq!(leaves, expected);
    }
}
