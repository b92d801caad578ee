//! A sum tree with a min tree over the same leaves, in f64: O(log n) update, prefix-sum
//! search and minimum, for prioritized sampling (Schaul et al. 2016).
//!
//! The trees are 8-ary: a node's 8 children are 64 contiguous bytes, one cache line, so a
//! search or an update over a million leaves touches 7 lines per tree instead of the 20 of a
//! binary tree (at that size the deep levels are not in cache, and the misses are the cost).
//!
//! Internal nodes are recomputed from their children on every update (never adjusted by a
//! delta), so rounding does not accumulate; still, [`SumTree::repair_drift`] compares the root
//! with an exact (compensated) sum of the leaves and rebuilds the tree when they disagree, as
//! Reverb does, because a long-running server must not trust that invariant blindly.

/// Children per node.
const FANOUT: usize = 8;

/// Leaves `0..capacity` with values ≥ 0; an empty leaf is 0 (and +∞ in the min tree).
#[derive(Debug, Clone, PartialEq)]
pub struct SumTree {
    /// Levels from the root (one node) down to the leaves; every level below the root holds
    /// a whole number of sibling groups.
    sum: Vec<Vec<f64>>,
    min: Vec<Vec<f64>>,
}

impl SumTree {
    /// A tree of `capacity` empty leaves.
    pub fn new(capacity: usize) -> Self {
        let mut sizes = vec![capacity.max(1).next_multiple_of(FANOUT)];
        while sizes[0] > FANOUT {
            sizes.insert(0, (sizes[0] / FANOUT).next_multiple_of(FANOUT));
        }
        sizes.insert(0, 1);
        Self {
            sum: sizes.iter().map(|&n| vec![0.0; n]).collect(),
            min: sizes.iter().map(|&n| vec![f64::INFINITY; n]).collect(),
        }
    }

    /// Number of leaves the tree holds (≥ the requested capacity).
    pub fn size(&self) -> usize {
        self.leaves().len()
    }

    /// Bytes the two trees occupy.
    pub fn bytes(&self) -> usize {
        2 * 8 * self.sum.iter().map(Vec::len).sum::<usize>()
    }

    /// The value of leaf `i`.
    pub fn get(&self, i: usize) -> f64 {
        self.leaves()[i]
    }

    /// Sets leaf `i` to `value` (0 empties it).
    pub fn set(&mut self, i: usize, value: f64) {
        debug_assert!(value >= 0.0 && value.is_finite(), "priority {value}");
        let leaf = self.sum.len() - 1;
        self.sum[leaf][i] = value;
        self.min[leaf][i] = if value > 0.0 { value } else { f64::INFINITY };
        let mut node = i;
        for level in (0..leaf).rev() {
            node /= FANOUT;
            self.recompute(level, node);
        }
    }

    /// Recomputes node `node` of `level` from its children.
    fn recompute(&mut self, level: usize, node: usize) {
        let children = FANOUT * node..FANOUT * (node + 1);
        self.sum[level][node] = self.sum[level + 1][children.clone()].iter().sum();
        self.min[level][node] = self.min[level + 1][children]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
    }

    /// Sum of all leaves.
    pub fn total(&self) -> f64 {
        self.sum[0][0]
    }

    /// Smallest non-empty leaf (+∞ when all are empty).
    pub fn min(&self) -> f64 {
        self.min[0][0]
    }

    /// The leaf where the running sum passes `mass` ∈ [0, total): leaf i is found with
    /// probability value_i / total when `mass` is uniform.
    pub fn find(&self, mass: f64) -> usize {
        let mut mass = mass;
        let mut node = 0;
        for level in &self.sum[1..] {
            let first = FANOUT * node;
            let children = &level[first..first + FANOUT];
            // Rounding can leave mass past the last child; then the last non-empty one.
            let mut chosen = None;
            let mut last_non_empty = 0;
            for (c, &v) in children.iter().enumerate() {
                if v > 0.0 {
                    last_non_empty = c;
                    if mass < v {
                        chosen = Some(c);
                        break;
                    }
                    mass -= v;
                }
            }
            node = first
                + chosen.unwrap_or_else(|| {
                    // Keep the mass past the end, so the walk ends on the last non-empty leaf.
                    mass = children[last_non_empty];
                    last_non_empty
                });
        }
        node
    }

    /// Compares the root with the compensated sum of the leaves and rebuilds every internal
    /// node when they differ by more than `tolerance` (relative). Returns whether it rebuilt.
    pub fn repair_drift(&mut self, tolerance: f64) -> bool {
        let exact = neumaier_sum(self.leaves());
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
        for level in (0..self.sum.len() - 1).rev() {
            // Padding nodes past the last sibling group below have no children (and stay 0).
            for node in 0..self.sum[level + 1].len() / FANOUT {
                self.recompute(level, node);
            }
        }
    }

    /// Every leaf value, in order (`size()` of them).
    pub fn leaves(&self) -> &[f64] {
        self.sum.last().map_or(&[], Vec::as_slice)
    }

    /// A tree with these leaves (as saved by [`SumTree::leaves`]).
    pub fn from_leaves(capacity: usize, leaves: &[f64]) -> Self {
        let mut tree = Self::new(capacity);
        let leaf = tree.sum.len() - 1;
        for (i, &v) in leaves.iter().enumerate().take(tree.size()) {
            tree.sum[leaf][i] = v;
            tree.min[leaf][i] = if v > 0.0 { v } else { f64::INFINITY };
        }
        tree.rebuild();
        tree
    }

    /// Overwrites the root, for tests of the drift guard.
    #[cfg(test)]
    fn perturb_root(&mut self, factor: f64) {
        self.sum[0][0] *= factor;
    }
}

/// Neumaier's compensated sum.
fn neumaier_sum(values: &[f64]) -> f64 {
    let mut sum = 0.0;
    let mut compensation = 0.0;
    for &v in values {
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
    fn leaves_round_trip() {
        let mut tree = SumTree::new(10);
        for i in 0..10 {
            tree.set(i, i as f64 * 0.5);
        }
        let again = SumTree::from_leaves(10, tree.leaves());
        assert_eq!(again, tree);
    }
}
