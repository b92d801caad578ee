//! The replay table: a capacity-bounded FIFO of n-step transitions with prioritized
//! (Schaul et al. 2016) or uniform sampling.
//!
//! - Prioritized: P(i) = p_i^α / Σ_k p_k^α, sampled stratified (one draw per equal slice of the
//!   total mass); importance weights w_i = (N·P(i))^−β divided by the largest possible weight,
//!   (N·P_min)^−β, which leaves w_i = (p_i^α / min_k p_k^α)^−β. New transitions take the
//!   priority their actor computed (Ape-X), or the largest priority seen so far; every priority
//!   gets ε added before α is applied.
//! - Keys are (generation << 32 | slot): a slot's generation grows each time it is reused, so
//!   a priority update that arrives after its transition was evicted is recognised as stale and
//!   ignored (and counted) instead of changing whichever transition took the slot.
//! - Compact storage: ranges stay u16 millimetres, and every scan is stored once however many
//!   transitions refer to it (consecutive observations share FRAMES − 1 scans, and an n-step
//!   transition's next observation is a later transition's observation). Scans are found by
//!   the ids the actors give them among the recently stored ones (sharing only happens between
//!   neighbours in a stream), compared in full before they are shared, and reference-counted
//!   so that evicting a transition frees what nothing else uses.

use crate::blocks::BlockVec;
use crate::sum_tree::{SumTree, prefetch};
use throng_shared::config::{Config, TableKind};
use throng_shared::seed::Rng;
use throng_shared::wire::{
    ACTION_DIM, FRAMES, MAX_BEAMS, MAX_PRIORITY, PriorityUpdate, STATE_DIM, Transition,
};

/// Slots per storage block (a snapshot copies at most a block per write).
const SLOTS_PER_BLOCK: usize = 1024;
/// Scans per storage block.
const SCANS_PER_BLOCK: usize = 64;
/// References of one transition to the scan store: its observation's frames, then its next
/// observation's.
const SCAN_REFS: usize = 2 * FRAMES;

/// One stored transition (its scans live in the scan store).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Slot {
    /// Scan-store entries: the observation's frames, then the next observation's.
    pub scans: [u32; SCAN_REFS],
    /// s_t's state vector.
    pub obs_state: [f32; STATE_DIM],
    /// s_{t+k}'s state vector.
    pub next_state: [f32; STATE_DIM],
    /// a_t.
    pub action: [f32; ACTION_DIM],
    /// The discrete action's index.
    pub action_index: u32,
    /// R_t.
    pub reward: f32,
    /// γ^k or 0.
    pub discount: f32,
    /// k.
    pub steps: u32,
    /// Times this slot has been written.
    pub generation: u32,
    /// p^α as held in the sum tree.
    pub priority: f64,
}

/// Ways per set of [`RecentScans`].
const WAYS: usize = 4;
/// Sets of [`RecentScans`] (128 KiB in all).
const SETS: usize = 2048;
/// An empty way.
const NO_ENTRY: u32 = u32::MAX;

/// Where recently stored scans are, by id: a set-associative cache of `SETS` × `WAYS` ids.
/// Transitions share scans only with their neighbours in their stream, so the recent scans
/// are all that sharing needs, and a lookup here stays in cache where a map of every stored
/// scan (a million) would miss. An id pushed out only costs a duplicate of its scan.
#[derive(Debug, Clone)]
struct RecentScans {
    sets: Vec<RecentSet>,
}

/// One set: its ways and the one to give way next (in turn, so the oldest goes).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct RecentSet {
    ids: [u64; WAYS],
    entries: [u32; WAYS],
    next: u32,
}

impl RecentScans {
    fn new() -> Self {
        let empty = RecentSet {
            ids: [0; WAYS],
            entries: [NO_ENTRY; WAYS],
            next: 0,
        };
        Self {
            sets: vec![empty; SETS],
        }
    }

    /// The set of `id` (Fibonacci hashing: the top bits of id · 2^64/φ).
    fn index(id: u64) -> usize {
        (id.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> (64 - SETS.trailing_zeros())) as usize
    }

    fn set(&self, id: u64) -> &RecentSet {
        &self.sets[Self::index(id)]
    }

    fn set_mut(&mut self, id: u64) -> &mut RecentSet {
        &mut self.sets[Self::index(id)]
    }

    fn get(&self, id: u64) -> Option<u32> {
        let set = self.set(id);
        (0..WAYS).find_map(|w| {
            (set.entries[w] != NO_ENTRY && set.ids[w] == id).then_some(set.entries[w])
        })
    }

    /// Remembers `entry` for `id`, unless `id` is already there (with other ranges: an actor
    /// restarted with the same ids), which keeps its entry.
    fn insert(&mut self, id: u64, entry: u32) {
        let set = self.set_mut(id);
        if (0..WAYS).any(|w| set.entries[w] != NO_ENTRY && set.ids[w] == id) {
            return;
        }
        let way = (0..WAYS)
            .find(|&w| set.entries[w] == NO_ENTRY)
            .unwrap_or_else(|| {
                let way = set.next as usize;
                set.next = (set.next + 1) % WAYS as u32;
                way
            });
        set.ids[way] = id;
        set.entries[way] = entry;
    }

    /// Forgets `id` if it names `entry`.
    fn remove(&mut self, id: u64, entry: u32) {
        let set = self.set_mut(id);
        for w in 0..WAYS {
            if set.entries[w] == entry && set.ids[w] == id {
                set.entries[w] = NO_ENTRY;
            }
        }
    }

    fn bytes(&self) -> usize {
        self.sets.len() * std::mem::size_of::<RecentSet>()
    }
}

/// The scans, each once, with reference counts.
#[derive(Debug, Clone)]
pub struct ScanStore {
    /// `beams` u16 per entry.
    pub data: BlockVec<u16>,
    /// The id of each entry.
    pub ids: BlockVec<u64>,
    refs: Vec<u32>,
    free: Vec<u32>,
    recent: RecentScans,
}

impl ScanStore {
    fn new(beams: usize) -> Self {
        Self {
            data: BlockVec::new(beams, SCANS_PER_BLOCK),
            ids: BlockVec::new(1, SCANS_PER_BLOCK),
            refs: Vec::new(),
            free: Vec::new(),
            recent: RecentScans::new(),
        }
    }

    /// The entry holding scan `id` with ranges `ranges`, shared if present, new otherwise.
    fn acquire(&mut self, id: u64, ranges: &[u16]) -> u32 {
        if let Some(entry) = self.recent.get(id)
            && self.get(entry) == ranges
        {
            self.refs[entry as usize] += 1;
            return entry;
        }
        let entry = match self.free.pop() {
            Some(entry) => {
                self.data.record_mut(entry as usize).copy_from_slice(ranges);
                *self.ids.get_mut(entry as usize) = id;
                entry
            }
            None => {
                let entry = self.refs.len() as u32;
                self.data.push_record(ranges);
                self.ids.push(id);
                self.refs.push(0);
                entry
            }
        };
        self.refs[entry as usize] = 1;
        self.recent.insert(id, entry);
        entry
    }

    fn release(&mut self, entry: u32) {
        let e = entry as usize;
        self.refs[e] -= 1;
        if self.refs[e] == 0 {
            self.recent.remove(*self.ids.get(e), entry);
            self.free.push(entry);
        }
    }

    /// The ranges of `entry`.
    pub fn get(&self, entry: u32) -> &[u16] {
        self.data.record(entry as usize)
    }

    /// Entries in use.
    pub fn live(&self) -> usize {
        self.refs.len() - self.free.len()
    }

    fn bytes(&self) -> usize {
        self.data.bytes()
            + self.ids.bytes()
            + self.refs.capacity() * 4
            + self.free.capacity() * 4
            + self.recent.bytes()
    }
}

/// One sampled transition: where it is, its key and its importance weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampled {
    /// The slot.
    pub slot: usize,
    /// The key for priority updates.
    pub key: u64,
    /// The importance weight.
    pub weight: f32,
}

/// Counters of the table.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TableCounters {
    /// Transitions inserted.
    pub inserted: u64,
    /// Transitions evicted.
    pub evicted: u64,
    /// Transitions sampled.
    pub sampled: u64,
    /// Priority updates applied.
    pub priority_updates: u64,
    /// Priority updates ignored as stale.
    pub stale_updates: u64,
}

/// The table.
#[derive(Debug, Clone)]
pub struct Table {
    kind: TableKind,
    capacity: usize,
    alpha: f64,
    beams: usize,
    slots: BlockVec<Slot>,
    /// The next slot to write (the oldest one once full).
    cursor: usize,
    scans: ScanStore,
    tree: SumTree,
    max_priority: f64,
    rng: Rng,
    counters: TableCounters,
    /// Scratch of [`Table::sample`]: the slots drawn and the masses searched for.
    drawn: Vec<usize>,
    masses: Vec<f64>,
    /// Scratch of [`Table::update_priorities`].
    leaf_updates: Vec<(usize, f64)>,
}

/// Added to every |δ| so that no transition's priority is 0 (and none is never sampled).
const PRIORITY_EPSILON: f64 = 1e-6;

impl Table {
    /// An empty table of `config` (`[replay]`, `ablation.replay_table`) for scans of `beams`
    /// beams, sampling from `seed`.
    pub fn new(config: &Config, beams: usize, seed: u64) -> Self {
        let (kind, config) = (config.ablation.replay_table, &config.replay);
        Self {
            kind,
            capacity: config.capacity,
            alpha: config.alpha,
            beams,
            slots: BlockVec::new(1, SLOTS_PER_BLOCK),
            cursor: 0,
            scans: ScanStore::new(beams),
            tree: SumTree::new(if kind == TableKind::Prioritized {
                config.capacity
            } else {
                1
            }),
            max_priority: 1.0,
            rng: Rng::new(seed),
            counters: TableCounters::default(),
            drawn: Vec::new(),
            masses: Vec::new(),
            leaf_updates: Vec::new(),
        }
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether the table is empty.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The counters.
    pub fn counters(&self) -> TableCounters {
        self.counters
    }

    /// Bytes the table holds (storage, tree and the recent-scan cache).
    pub fn bytes(&self) -> usize {
        self.slots.bytes() + self.scans.bytes() + self.tree.bytes()
    }

    /// Scan-store entries in use.
    pub fn live_scans(&self) -> usize {
        self.scans.live()
    }

    /// Stores a (validated) transition, evicting the oldest when full; returns its key.
    pub fn insert(&mut self, t: &Transition) -> u64 {
        let mut scans = [0u32; SCAN_REFS];
        let frames = t
            .obs
            .scans
            .iter()
            .zip(&t.obs.scan_ids)
            .chain(t.next_obs.scans.iter().zip(&t.next_obs.scan_ids));
        for &id in t.obs.scan_ids.iter().chain(&t.next_obs.scan_ids) {
            prefetch(self.scans.recent.set(id));
        }
        for (entry, (ranges, &id)) in scans.iter_mut().zip(frames) {
            *entry = self.scans.acquire(id, &ranges[..self.beams]);
        }
        let raw = if t.priority >= 0.0 {
            f64::from(t.priority) + PRIORITY_EPSILON
        } else {
            self.max_priority
        };
        self.max_priority = self.max_priority.max(raw);
        let priority = raw.powf(self.alpha);
        let mut slot = Slot {
            scans,
            obs_state: t.obs.state,
            next_state: t.next_obs.state,
            action: t.action,
            action_index: t.action_index,
            reward: t.reward,
            discount: t.discount,
            steps: t.steps,
            generation: 0,
            priority,
        };
        let index = self.cursor;
        if self.slots.len() < self.capacity {
            self.slots.push(slot);
        } else {
            let old = *self.slots.get(index);
            for entry in old.scans {
                self.scans.release(entry);
            }
            slot.generation = old.generation.wrapping_add(1);
            *self.slots.get_mut(index) = slot;
            self.counters.evicted += 1;
        }
        if self.kind == TableKind::Prioritized {
            self.tree.set(index, priority);
        }
        self.cursor = (self.cursor + 1) % self.capacity;
        self.counters.inserted += 1;
        key(index, slot.generation)
    }

    /// Draws `n` transitions with importance exponent `beta` into `out` (cleared first). The
    /// table must not be empty.
    pub fn sample(&mut self, n: usize, beta: f64, out: &mut Vec<Sampled>) {
        out.clear();
        let size = self.len();
        assert!(size > 0, "sampling an empty table");
        self.drawn.clear();
        match self.kind {
            TableKind::Uniform => {
                for _ in 0..n {
                    self.drawn.push(self.rng.below(size as u64) as usize);
                }
            }
            TableKind::Prioritized => {
                let total = self.tree.total();
                let segment = total / n as f64;
                self.masses.clear();
                for j in 0..n {
                    let mass = (j as f64 + self.rng.uniform()) * segment;
                    self.masses.push(mass.min(total * (1.0 - 1e-15)));
                }
                self.drawn.resize(n, 0);
                self.tree.find_many(&mut self.masses, &mut self.drawn);
            }
        }
        // The slots' lines are fetched together before their generations are read.
        for slot in &mut self.drawn {
            *slot = (*slot).min(size - 1);
            prefetch(self.slots.get(*slot));
        }
        let min = self.tree.min();
        for &slot in &self.drawn {
            let weight = match self.kind {
                TableKind::Uniform => 1.0,
                TableKind::Prioritized => (self.tree.get(slot) / min).powf(-beta) as f32,
            };
            out.push(Sampled {
                slot,
                key: key(slot, self.slots.get(slot).generation),
                weight,
            });
        }
        self.counters.sampled += n as u64;
    }

    /// Writes the transition in `slot` into `out` (ranges past the configured beams are 0).
    pub fn fill(&self, slot: usize, out: &mut Transition) {
        let s = self.slots.get(slot);
        let (obs_refs, next_refs) = s.scans.split_at(FRAMES);
        for (frame, &entry) in out.obs.scans.iter_mut().zip(obs_refs) {
            frame[..self.beams].copy_from_slice(self.scans.get(entry));
            frame[self.beams..MAX_BEAMS].fill(0);
        }
        for (frame, &entry) in out.next_obs.scans.iter_mut().zip(next_refs) {
            frame[..self.beams].copy_from_slice(self.scans.get(entry));
            frame[self.beams..MAX_BEAMS].fill(0);
        }
        for (id, &entry) in out.obs.scan_ids.iter_mut().zip(obs_refs) {
            *id = *self.scans.ids.get(entry as usize);
        }
        for (id, &entry) in out.next_obs.scan_ids.iter_mut().zip(next_refs) {
            *id = *self.scans.ids.get(entry as usize);
        }
        out.obs.state = s.obs_state;
        out.next_obs.state = s.next_state;
        out.action = s.action;
        out.action_index = s.action_index;
        out.reward = s.reward;
        out.discount = s.discount;
        out.steps = s.steps;
        out.priority = (s.priority.powf(1.0 / self.alpha.max(f64::MIN_POSITIVE))) as f32;
    }

    /// Sets the priority of each transition under its key to |δ| = `priority` (plus ε, to
    /// the α); stale keys (and non-finite priorities) change nothing and are counted.
    pub fn update_priorities(&mut self, updates: &[PriorityUpdate]) {
        self.leaf_updates.clear();
        for u in updates {
            let (slot, generation) = split_key(u.key);
            if slot >= self.len()
                || self.slots.get(slot).generation != generation
                || !u.priority.is_finite()
            {
                self.counters.stale_updates += 1;
                continue;
            }
            // Bounded: one runaway |δ| must not become every new transition's priority.
            let raw = f64::from(u.priority.abs().min(MAX_PRIORITY)) + PRIORITY_EPSILON;
            self.max_priority = self.max_priority.max(raw);
            let p = raw.powf(self.alpha);
            self.slots.get_mut(slot).priority = p;
            self.leaf_updates.push((slot, p));
            self.counters.priority_updates += 1;
        }
        if self.kind == TableKind::Prioritized {
            self.tree.set_many(&self.leaf_updates);
        }
    }

    /// [`Table::update_priorities`] for one key; returns false when it was stale.
    pub fn update_priority(&mut self, key: u64, priority: f32) -> bool {
        let applied = self.counters.priority_updates;
        self.update_priorities(&[PriorityUpdate {
            key,
            priority,
            reserved: 0,
        }]);
        self.counters.priority_updates > applied
    }

    /// Runs the sum tree's drift guard; returns whether it had to rebuild.
    pub fn repair_drift(&mut self) -> bool {
        self.kind == TableKind::Prioritized && self.tree.repair_drift(1e-9)
    }

    /// The stored slots, oldest first.
    pub fn slots_oldest_first(&self) -> impl Iterator<Item = &Slot> {
        let n = self.len();
        let start = if n < self.capacity { 0 } else { self.cursor };
        (0..n).map(move |i| self.slots.get((start + i) % n))
    }

    /// Priority (p^α) of `slot`.
    pub fn priority(&self, slot: usize) -> f64 {
        self.slots.get(slot).priority
    }

    /// A copy that shares storage blocks until either side writes (see [`BlockVec`]).
    pub fn freeze(&self) -> Frozen {
        Frozen {
            slots: self.slots.clone(),
            scans: self.scans.data.clone(),
            scan_ids: self.scans.ids.clone(),
            cursor: self.cursor,
            max_priority: self.max_priority,
            rng: self.rng.clone(),
            counters: self.counters,
        }
    }

    /// Rebuilds a table from a frozen copy (the derived parts: reference counts, free list,
    /// recent scans and sum tree, are recomputed).
    pub fn thaw(config: &Config, beams: usize, frozen: Frozen) -> Result<Self, String> {
        let mut table = Self::new(config, beams, 0);
        Self::check_frozen(&frozen, config.replay.capacity, beams)?;
        let entries = frozen.scan_ids.len();
        let mut refs = vec![0u32; entries];
        for slot in frozen.slots.iter() {
            for &e in &slot.scans {
                refs[e as usize] += 1;
            }
        }
        let mut free: Vec<u32> = (0..entries as u32)
            .filter(|&e| refs[e as usize] == 0)
            .collect();
        // Reuse low entries first.
        free.reverse();
        if table.kind == TableKind::Prioritized {
            let leaves: Vec<(usize, f64)> = frozen
                .slots
                .iter()
                .enumerate()
                .map(|(i, slot)| (i, slot.priority))
                .collect();
            table.tree.set_many(&leaves);
        }
        table.slots = frozen.slots;
        table.scans.data = frozen.scans;
        table.scans.ids = frozen.scan_ids;
        table.scans.refs = refs;
        table.scans.free = free;
        table.cursor = frozen.cursor;
        table.max_priority = frozen.max_priority;
        table.rng = frozen.rng;
        table.counters = frozen.counters;
        // The newest scans, as the live table remembers them.
        let mut recent = RecentScans::new();
        for slot in table.slots_oldest_first() {
            for &e in &slot.scans {
                recent.insert(*table.scans.ids.get(e as usize), e);
            }
        }
        table.scans.recent = recent;
        Ok(table)
    }

    /// Whether a frozen table read from a file is one this table could have frozen: every
    /// index inside what it indexes, every count within the capacity, every priority a
    /// priority. A file can pass its checksum and still fail these (a writer's bug, another
    /// build); thawing it would panic or corrupt sampling.
    fn check_frozen(frozen: &Frozen, capacity: usize, beams: usize) -> Result<(), String> {
        // `scans` counts whole scans of `beams` ranges.
        let len = frozen.slots.len();
        let entries = frozen.scan_ids.len();
        if len > capacity {
            return Err(format!("{len} slots for a capacity of {capacity}"));
        }
        let cursor_ok = if len < capacity {
            frozen.cursor == len
        } else {
            frozen.cursor < capacity
        };
        if !cursor_ok {
            return Err(format!(
                "write cursor {} does not fit {len} slots of {capacity}",
                frozen.cursor
            ));
        }
        if frozen.scans.len() != entries {
            return Err(format!(
                "{} stored scans of {beams} beams for {entries} scan ids",
                frozen.scans.len()
            ));
        }
        if !(frozen.max_priority.is_finite() && frozen.max_priority >= 0.0) {
            return Err(format!("maximum priority {}", frozen.max_priority));
        }
        for (i, slot) in frozen.slots.iter().enumerate() {
            if let Some(&e) = slot.scans.iter().find(|&&e| e as usize >= entries) {
                return Err(format!("slot {i} refers to scan {e} of {entries}"));
            }
            if !(slot.priority.is_finite() && slot.priority >= 0.0) {
                return Err(format!("slot {i} has priority {}", slot.priority));
            }
        }
        Ok(())
    }
}

/// What a snapshot saves of a table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Frozen {
    /// The slots.
    pub slots: BlockVec<Slot>,
    /// The scan store's ranges.
    pub scans: BlockVec<u16>,
    /// The scan store's ids.
    pub scan_ids: BlockVec<u64>,
    /// The next slot to write.
    pub cursor: usize,
    /// Largest priority seen.
    pub max_priority: f64,
    /// The sampler's state.
    pub rng: Rng,
    /// The counters.
    pub counters: TableCounters,
}

/// [`Frozen`] as read back from a snapshot: the same fields in the same order, as vectors.
#[derive(Debug, serde::Deserialize)]
#[allow(missing_docs)]
pub struct FrozenVecs {
    pub slots: Vec<Slot>,
    pub scans: Vec<u16>,
    pub scan_ids: Vec<u64>,
    pub cursor: usize,
    pub max_priority: f64,
    pub rng: Rng,
    pub counters: TableCounters,
}

impl FrozenVecs {
    /// Into blocks laid out as a table for scans of `beams` beams lays them out.
    pub fn into_frozen(self, beams: usize) -> Frozen {
        Frozen {
            slots: BlockVec::from_vec(1, SLOTS_PER_BLOCK, self.slots),
            scans: BlockVec::from_vec(beams, SCANS_PER_BLOCK, self.scans),
            scan_ids: BlockVec::from_vec(1, SCANS_PER_BLOCK, self.scan_ids),
            cursor: self.cursor,
            max_priority: self.max_priority,
            rng: self.rng,
            counters: self.counters,
        }
    }
}

fn key(slot: usize, generation: u32) -> u64 {
    (u64::from(generation) << 32) | slot as u64
}

fn split_key(key: u64) -> (usize, u32) {
    ((key & 0xffff_ffff) as usize, (key >> 32) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::config::Config;

    use crate::synthetic::SyntheticStream as Stream;

    fn table(capacity: usize, kind: &str) -> Table {
        let config = Config::from_toml(
            &format!("[dqn]\nbatch_size = 1\n[replay]\ncapacity = {capacity}\nmin_size = 1\n[ablation]\nreplay_table = \"{kind}\"\n"),
            "t",
        )
        .unwrap();
        Table::new(&config, 360, 7)
    }

    fn blank() -> Transition {
        Stream::new(0, &Config::default()).next_transition()
    }

    #[test]
    fn an_inserted_transition_reads_back_identically() {
        let mut t = table(100, "prioritized");
        let mut stream = Stream::new(1, &Config::default());
        let originals: Vec<Transition> = (0..50).map(|_| stream.next_transition()).collect();
        for o in &originals {
            t.insert(o);
        }
        let mut out = blank();
        for (i, o) in originals.iter().enumerate() {
            t.fill(i, &mut out);
            assert_eq!(out.obs, o.obs);
            assert_eq!(out.next_obs, o.next_obs);
            assert_eq!((out.reward, out.action_index), (o.reward, o.action_index));
        }
    }

    #[test]
    fn consecutive_transitions_share_their_scans() {
        let mut t = table(1000, "prioritized");
        let mut stream = Stream::new(2, &Config::default());
        for _ in 0..1000 {
            t.insert(&stream.next_transition());
        }
        // 1000 transitions over steps 0..1003: each scan is stored once.
        assert_eq!(t.live_scans(), 1003);
    }

    #[test]
    fn interleaved_streams_still_share_their_scans() {
        // 16 streams, a batch of 32 from each in turn: a scan comes back 16 batches later.
        let mut t = table(30_000, "prioritized");
        let mut streams: Vec<Stream> = (0..16)
            .map(|i| Stream::new(100 + i, &Config::default()))
            .collect();
        for round in 0..40 {
            for stream in &mut streams {
                for _ in 0..32 {
                    t.insert(&stream.next_transition());
                }
            }
            let per_stream = 32 * (round + 1) + 3;
            assert_eq!(t.live_scans(), 16 * per_stream);
        }
    }

    #[test]
    fn fifo_eviction_keeps_exactly_the_newest_capacity_items() {
        let mut t = table(100, "uniform");
        let mut stream = Stream::new(3, &Config::default());
        for _ in 0..357 {
            t.insert(&stream.next_transition());
        }
        assert_eq!(t.len(), 100);
        assert_eq!(t.counters().evicted, 257);
        let rewards: Vec<f32> = t.slots_oldest_first().map(|s| s.reward).collect();
        assert_eq!(rewards, (257..357).map(|r| r as f32).collect::<Vec<_>>());
        // Evicted scans are freed: only the newest 100 transitions' scans remain, steps
        // 257 − 2 (their first observation's oldest frame) to 356 + 3 (the last next one).
        assert_eq!(t.live_scans(), 105);
    }

    #[test]
    fn a_stale_key_update_changes_nothing() {
        let mut t = table(10, "prioritized");
        let mut stream = Stream::new(4, &Config::default());
        let first = t.insert(&stream.next_transition());
        for _ in 0..10 {
            t.insert(&stream.next_transition());
        }
        // Slot 0 now holds another transition; the old key must not touch it.
        let before = t.priority(0);
        assert!(!t.update_priority(first, 100.0));
        assert_eq!(t.priority(0), before);
        assert_eq!(t.counters().stale_updates, 1);
        let mut sampled = Vec::new();
        t.sample(4, 0.4, &mut sampled);
        assert!(t.update_priority(sampled[0].key, 2.0));
    }

    #[test]
    fn sampled_frequencies_match_p_alpha_chi_square() {
        let n = 50;
        let mut t = table(n, "prioritized");
        let mut stream = Stream::new(5, &Config::default());
        let mut keys = Vec::new();
        for _ in 0..n {
            keys.push(t.insert(&stream.next_transition()));
        }
        let priorities: Vec<f32> = (0..n).map(|i| 0.1 + (i % 7) as f32 * 0.6).collect();
        for (k, &p) in keys.iter().zip(&priorities) {
            t.update_priority(*k, p);
        }
        let alpha = 0.6;
        let mass: Vec<f64> = priorities
            .iter()
            .map(|&p| (f64::from(p) + 1e-6).powf(alpha))
            .collect();
        let total: f64 = mass.iter().sum();
        let mut counts = vec![0u64; n];
        let mut out = Vec::new();
        let draws = 200_000;
        for _ in 0..draws / 64 {
            t.sample(64, 0.4, &mut out);
            for s in &out {
                counts[s.slot] += 1;
            }
        }
        let drawn: u64 = counts.iter().sum();
        let chi2: f64 = counts
            .iter()
            .zip(&mass)
            .map(|(&c, &m)| {
                let expected = drawn as f64 * m / total;
                (c as f64 - expected).powi(2) / expected
            })
            .sum();
        // 49 degrees of freedom: the 99.9% quantile is 85.4. (Stratification only lowers it.)
        assert!(chi2 < 85.4, "chi-square {chi2}");
    }

    #[test]
    fn importance_weights_equal_the_formula() {
        let mut t = table(8, "prioritized");
        let mut stream = Stream::new(6, &Config::default());
        let keys: Vec<u64> = (0..8)
            .map(|_| t.insert(&stream.next_transition()))
            .collect();
        let priorities = [0.5f32, 1.0, 2.0, 4.0, 0.25, 3.0, 1.5, 0.75];
        for (k, &p) in keys.iter().zip(&priorities) {
            t.update_priority(*k, p);
        }
        let alpha = 0.6;
        let beta = 0.7;
        let p: Vec<f64> = priorities
            .iter()
            .map(|&x| (f64::from(x) + 1e-6).powf(alpha))
            .collect();
        let total: f64 = p.iter().sum();
        let n = 8.0;
        let max_w = (n * p.iter().copied().fold(f64::INFINITY, f64::min) / total).powf(-beta);
        let mut out = Vec::new();
        t.sample(64, beta, &mut out);
        for s in &out {
            let expected = (n * p[s.slot] / total).powf(-beta) / max_w;
            assert!(
                (f64::from(s.weight) - expected).abs() < 1e-5,
                "{} vs {expected}",
                s.weight
            );
        }
    }

    #[test]
    fn new_transitions_take_the_actors_priority_or_the_maximum() {
        let mut t = table(8, "prioritized");
        let mut stream = Stream::new(8, &Config::default());
        let mut with = stream.next_transition();
        with.priority = 3.0;
        t.insert(&with);
        assert!((t.priority(0) - (3.0f64 + 1e-6).powf(0.6)).abs() < 1e-9);
        t.insert(&stream.next_transition()); // NO_PRIORITY: the maximum so far
        assert_eq!(t.priority(1), t.priority(0));
    }

    #[test]
    fn an_inconsistent_frozen_table_is_refused_not_thawed() {
        let config = Config::from_toml("[replay]\ncapacity = 300\nmin_size = 64\n", "t").unwrap();
        let mut t = Table::new(&config, 360, 9);
        let mut stream = Stream::new(9, &Config::default());
        for _ in 0..100 {
            t.insert(&stream.next_transition());
        }
        let refuse = |edit: &dyn Fn(&mut Frozen), what: &str| {
            let mut frozen = t.freeze();
            edit(&mut frozen);
            let err = Table::thaw(&config, 360, frozen).err();
            assert!(err.as_deref().is_some_and(|e| e.contains(what)), "{err:?}");
        };
        refuse(&|f| f.cursor = 7, "write cursor");
        refuse(&|f| f.max_priority = f64::NAN, "maximum priority");
        refuse(
            &|f| f.slots.get_mut(5).scans[2] = u32::MAX,
            "slot 5 refers to scan",
        );
        refuse(
            &|f| f.slots.get_mut(9).priority = -1.0,
            "slot 9 has priority",
        );
        let small = Config::from_toml("[replay]\ncapacity = 80\nmin_size = 64\n", "t").unwrap();
        assert!(Table::thaw(&small, 360, t.freeze()).is_err());
        assert!(Table::thaw(&config, 360, t.freeze()).is_ok());
    }

    #[test]
    fn freeze_and_thaw_give_the_same_table() {
        let config = Config::from_toml("[replay]\ncapacity = 300\nmin_size = 64\n", "t").unwrap();
        let mut t = Table::new(&config, 360, 9);
        let mut stream = Stream::new(9, &Config::default());
        for _ in 0..500 {
            t.insert(&stream.next_transition());
        }
        let thawed = Table::thaw(&config, 360, t.freeze()).unwrap();
        let mut a = blank();
        let mut b = blank();
        for i in 0..300 {
            t.fill(i, &mut a);
            thawed.fill(i, &mut b);
            assert_eq!(a, b);
            assert_eq!(t.priority(i), thawed.priority(i));
        }
        assert_eq!(thawed.live_scans(), t.live_scans());
        assert_eq!(thawed.counters(), t.counters());
        // And both continue identically.
        let (mut t2, mut th2) = (t.clone(), thawed);
        let next = stream.next_transition();
        assert_eq!(t2.insert(&next), th2.insert(&next));
        let (mut x, mut y) = (Vec::new(), Vec::new());
        t2.sample(16, 0.5, &mut x);
        th2.sample(16, 0.5, &mut y);
        assert_eq!(x, y);
    }
}
