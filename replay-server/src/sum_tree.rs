//! A sum tree with a min tree over the same leaves, in f64: O(log n) update, prefix-sum
//! search and minimum, for prioritized sampling (Schaul et al. 2016).
//!
//! Internal nodes are recomputed from their children on every update (never adjusted by a
//! delta), so rounding does not accumulate; still, [`SumTree::repair_drift`] compares the root
//! with an exact (compensated) sum of the leaves and rebuilds the tree when they disagree, as
//! Reverb does, because a long-running server must not trust that invariant blindly.

/// Leaves `0..capacity` with values ≥ 0; an empty leaf is 0 (and +∞ in the min tree).
#[derive(Debug, Clone, PartialEq)]
pub struct SumTree {
    size: usize,
    sum: Vec<f64>,
    min: Vec<f64>,
}

impl SumTree {
    /// A tree of `capacity` empty leaves.
    pub fn new(capacity: usize) -> Self {
        let size = capacity.max(1).next_power_of_two();
        Self {
            size,
            sum: vec![0.0; 2 * size],
            min: vec![f64::INFINITY; 2 * size],
        }
    }

    /// Number of leaves the tree can hold (a power of two ≥ the requested capacity).
    pub fn size(&self) -> usize {
        self.size
    }

    /// The value of leaf `i`.
    pub fn get(&self, i: usize) -> f64 {
        self.sum[self.size + i]
    }

    /// Sets leaf `i` to `value` (0 empties it).
    pub fn set(&mut self, i: usize, value: f64) {
        debug_assert!(value >= 0.0 && value.is_finite(), "priority {value}");
        let mut node = self.size + i;
        self.sum[node] = value;
        self.min[node] = if value > 0.0 { value } else { f64::INFINITY };
        while node > 1 {
            node /= 2;
            self.sum[node] = self.sum[2 * node] + self.sum[2 * node + 1];
            self.min[node] = self.min[2 * node].min(self.min[2 * node + 1]);
        }
    }

    /// Sum of all leaves.
    pub fn total(&self) -> f64 {
        self.sum[1]
    }

    /// Smallest non-empty leaf (+∞ when all are empty).
    pub fn min(&self) -> f64 {
        self.min[1]
    }

    /// The leaf where the running sum passes `mass` ∈ [0, total): leaf i is found with
    /// probability value_i / total when `mass` is uniform.
    pub fn find(&self, mass: f64) -> usize {
        let mut mass = mass;
        let mut node = 1;
        while node < self.size {
            let left = 2 * node;
            if mass < self.sum[left] || self.sum[left + 1] == 0.0 {
                node = left;
            } else {
                mass -= self.sum[left];
                node = left + 1;
            }
        }
        // Rounding can walk into an empty leaf at the very end; step back to a non-empty one.
        let mut leaf = node - self.size;
        while self.sum[self.size + leaf] == 0.0 && leaf > 0 {
            leaf -= 1;
        }
        leaf
    }

    /// Compares the root with the compensated sum of the leaves and rebuilds every internal
    /// node when they differ by more than `tolerance` (relative). Returns whether it rebuilt.
    pub fn repair_drift(&mut self, tolerance: f64) -> bool {
        let exact = neumaier_sum(&self.sum[self.size..]);
        let root = self.total();
        let scale = exact.abs().max(f64::MIN_POSITIVE);
        if (root - exact).abs() / scale <= tolerance {
            return false;
        }
        for node in (1..self.size).rev() {
            self.sum[node] = self.sum[2 * node] + self.sum[2 * node + 1];
            self.min[node] = self.min[2 * node].min(self.min[2 * node + 1]);
        }
        true
    }

    /// Every leaf value, in order (`size()` of them).
    pub fn leaves(&self) -> &[f64] {
        &self.sum[self.size..]
    }

    /// A tree with these leaves (as saved by [`SumTree::leaves`]).
    pub fn from_leaves(capacity: usize, leaves: &[f64]) -> Self {
        let mut tree = Self::new(capacity);
        for (i, &v) in leaves.iter().enumerate().take(tree.size) {
            tree.sum[tree.size + i] = v;
            tree.min[tree.size + i] = if v > 0.0 { v } else { f64::INFINITY };
        }
        for node in (1..tree.size).rev() {
            tree.sum[node] = tree.sum[2 * node] + tree.sum[2 * node + 1];
            tree.min[node] = tree.min[2 * node].min(tree.min[2 * node + 1]);
        }
        tree
    }

    /// Overwrites the root, for tests of the drift guard.
    #[cfg(test)]
    fn perturb_root(&mut self, factor: f64) {
        self.sum[1] *= factor;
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
