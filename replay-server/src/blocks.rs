//! A vector kept in fixed-size blocks behind `Arc`, so that a snapshot is cheap and consistent.
//!
//! Cloning a [`BlockVec`] copies one pointer per block; afterwards, the first write to a block
//! that the clone still shares copies that block alone (`Arc::make_mut`). The replay server
//! freezes its table this way and writes the frozen copy to disk on another thread while
//! ingest goes on: the pause is the clone (microseconds), and each block touched during the
//! write costs one block copy.

use std::sync::Arc;

/// A growable vector of records of `record_len` elements of `T`, in blocks of a power of two
/// of records (so that finding a record's block is a shift, not a division).
#[derive(Debug, Clone)]
pub struct BlockVec<T: Clone> {
    blocks: Vec<Arc<Vec<T>>>,
    record_len: usize,
    /// log2 of the records per block.
    shift: u32,
    /// Records held.
    len: usize,
}

impl<T: Clone> BlockVec<T> {
    /// An empty vector of records of `record_len` elements, `records_per_block` (a power of
    /// two) to a block.
    pub fn new(record_len: usize, records_per_block: usize) -> Self {
        assert!(record_len > 0 && records_per_block.is_power_of_two());
        Self {
            blocks: Vec::new(),
            record_len,
            shift: records_per_block.trailing_zeros(),
            len: 0,
        }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends `value` as a record (of one element).
    pub fn push(&mut self, value: T) {
        self.push_record(std::slice::from_ref(&value));
    }

    /// Appends the record `values` (`record_len` of them).
    pub fn push_record(&mut self, values: &[T]) {
        assert_eq!(values.len(), self.record_len);
        if self.len == self.blocks.len() << self.shift {
            let capacity = self.record_len << self.shift;
            self.blocks.push(Arc::new(Vec::with_capacity(capacity)));
        }
        let last = self.blocks.len() - 1;
        Arc::make_mut(&mut self.blocks[last]).extend_from_slice(values);
        self.len += 1;
    }

    /// Where record `i` lies: its block and its first element there.
    fn locate(&self, i: usize) -> (usize, usize) {
        (
            i >> self.shift,
            (i & ((1 << self.shift) - 1)) * self.record_len,
        )
    }

    /// Record `i`.
    pub fn record(&self, i: usize) -> &[T] {
        let (block, at) = self.locate(i);
        &self.blocks[block][at..at + self.record_len]
    }

    /// Record `i`, mutably (copies its block first if a snapshot shares it).
    pub fn record_mut(&mut self, i: usize) -> &mut [T] {
        let (block, at) = self.locate(i);
        &mut Arc::make_mut(&mut self.blocks[block])[at..at + self.record_len]
    }

    /// The first element of record `i` (the element, for records of one).
    pub fn get(&self, i: usize) -> &T {
        let (block, at) = self.locate(i);
        &self.blocks[block][at]
    }

    /// [`BlockVec::get`], mutably (copies its block first if a snapshot shares it).
    pub fn get_mut(&mut self, i: usize) -> &mut T {
        let (block, at) = self.locate(i);
        &mut Arc::make_mut(&mut self.blocks[block])[at]
    }

    /// Every element, in order.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        self.blocks.iter().flat_map(|b| b.iter())
    }

    /// Bytes the elements occupy.
    pub fn bytes(&self) -> usize {
        ((self.blocks.len() * self.record_len) << self.shift) * std::mem::size_of::<T>()
    }

    /// The elements of `values` as records of `record_len`, `records_per_block` to a block.
    pub fn from_vec(record_len: usize, records_per_block: usize, values: Vec<T>) -> Self {
        let mut v = Self::new(record_len, records_per_block);
        for chunk in values.chunks(record_len << v.shift) {
            let mut block = Vec::with_capacity(record_len << v.shift);
            block.extend_from_slice(chunk);
            v.blocks.push(Arc::new(block));
        }
        v.len = values.len() / record_len;
        v
    }
}

/// Serialised as a plain sequence (read back into a `Vec` and [`BlockVec::from_vec`]).
impl<T: Clone + serde::Serialize> serde::Serialize for BlockVec<T> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = serializer.serialize_seq(Some(self.len * self.record_len))?;
        for item in self.iter() {
            seq.serialize_element(item)?;
        }
        seq.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clone_keeps_its_values_while_the_original_changes() {
        let mut v = BlockVec::new(1, 4);
        for i in 0..10 {
            v.push(i);
        }
        let frozen = v.clone();
        *v.get_mut(1) = 100;
        v.push(10);
        assert_eq!(
            frozen.iter().copied().collect::<Vec<_>>(),
            (0..10).collect::<Vec<_>>()
        );
        assert_eq!(*v.get(1), 100);
        assert_eq!(*v.get(2), 2);
        assert_eq!(v.len(), 11);
        // Only the written block was copied: the others are still shared.
        assert!(Arc::ptr_eq(&v.blocks[1], &frozen.blocks[1]));
        assert!(!Arc::ptr_eq(&v.blocks[0], &frozen.blocks[0]));
    }

    #[test]
    fn records_fill_blocks_and_read_back() {
        let mut v = BlockVec::new(3, 2);
        for r in 0..5u16 {
            v.push_record(&[r, r + 10, r + 20]);
        }
        assert_eq!(v.len(), 5);
        assert_eq!(v.blocks.len(), 3);
        assert_eq!(v.record(3), &[3, 13, 23]);
        let frozen = v.clone();
        v.record_mut(4).copy_from_slice(&[9, 9, 9]);
        assert_eq!(v.record(4), &[9, 9, 9]);
        assert_eq!(frozen.record(4), &[4, 14, 24]);
        let again = BlockVec::from_vec(3, 2, v.iter().copied().collect());
        assert_eq!(again.len(), 5);
        assert_eq!(again.record(4), &[9, 9, 9]);
        assert_eq!(again.bytes(), v.bytes());
    }
}
