//! A vector kept in fixed-size blocks behind `Arc`, so that a snapshot is cheap and consistent.
//!
//! Cloning a [`BlockVec`] copies one pointer per block; afterwards, the first write to a block
//! that the clone still shares copies that block alone (`Arc::make_mut`). The replay server
//! freezes its table this way and writes the frozen copy to disk on another thread while
//! ingest goes on: the pause is the clone (microseconds), and each block touched during the
//! write costs one block copy.

use std::sync::Arc;

/// A growable vector of `T` in blocks of `block_len` elements.
#[derive(Debug, Clone)]
pub struct BlockVec<T: Clone> {
    blocks: Vec<Arc<Vec<T>>>,
    block_len: usize,
    len: usize,
}

impl<T: Clone> BlockVec<T> {
    /// An empty vector whose blocks hold `block_len` elements.
    pub fn new(block_len: usize) -> Self {
        assert!(block_len > 0);
        Self {
            blocks: Vec::new(),
            block_len,
            len: 0,
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Elements per block.
    pub fn block_len(&self) -> usize {
        self.block_len
    }

    /// Appends `value`.
    pub fn push(&mut self, value: T) {
        self.extend_from_slice(std::slice::from_ref(&value));
    }

    /// Appends `values`, with one `make_mut` (an atomic operation) per block touched rather
    /// than per element.
    pub fn extend_from_slice(&mut self, mut values: &[T]) {
        while !values.is_empty() {
            if self.len == self.blocks.len() * self.block_len {
                self.blocks
                    .push(Arc::new(Vec::with_capacity(self.block_len)));
            }
            let last = self.blocks.len() - 1;
            let block = Arc::make_mut(&mut self.blocks[last]);
            let n = values.len().min(self.block_len - block.len());
            block.extend_from_slice(&values[..n]);
            self.len += n;
            values = &values[n..];
        }
    }

    /// Element `i`.
    pub fn get(&self, i: usize) -> &T {
        &self.blocks[i / self.block_len][i % self.block_len]
    }

    /// Element `i`, mutably (copies its block first if a snapshot shares it).
    pub fn get_mut(&mut self, i: usize) -> &mut T {
        &mut Arc::make_mut(&mut self.blocks[i / self.block_len])[i % self.block_len]
    }

    /// Elements `start..start + n`, which must lie within one block.
    pub fn slice(&self, start: usize, n: usize) -> &[T] {
        let block = &self.blocks[start / self.block_len];
        let at = start % self.block_len;
        &block[at..at + n]
    }

    /// Elements `start..start + n` mutably; they must lie within one block.
    pub fn slice_mut(&mut self, start: usize, n: usize) -> &mut [T] {
        let block = Arc::make_mut(&mut self.blocks[start / self.block_len]);
        let at = start % self.block_len;
        &mut block[at..at + n]
    }

    /// Every element, in order.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        self.blocks.iter().flat_map(|b| b.iter())
    }

    /// Bytes the elements occupy.
    pub fn bytes(&self) -> usize {
        self.blocks.len() * self.block_len * std::mem::size_of::<T>()
    }

    /// The elements of `values` in blocks of `block_len`.
    pub fn from_vec(block_len: usize, values: Vec<T>) -> Self {
        let mut v = Self::new(block_len);
        for chunk in values.chunks(block_len) {
            let mut block = Vec::with_capacity(block_len);
            block.extend_from_slice(chunk);
            v.blocks.push(Arc::new(block));
        }
        v.len = values.len();
        v
    }
}

/// Serialised as a plain sequence (read back into a `Vec` and [`BlockVec::from_vec`]).
impl<T: Clone + serde::Serialize> serde::Serialize for BlockVec<T> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = serializer.serialize_seq(Some(self.len))?;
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
        let mut v = BlockVec::new(4);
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
    fn extending_fills_blocks_across_their_boundaries() {
        let mut v = BlockVec::new(4);
        v.push(0);
        let frozen = v.clone();
        v.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8, 9]);
        assert_eq!(
            v.iter().copied().collect::<Vec<_>>(),
            (0..10).collect::<Vec<_>>()
        );
        assert_eq!(v.len(), 10);
        assert_eq!(v.blocks.len(), 3);
        assert_eq!(frozen.iter().copied().collect::<Vec<_>>(), vec![0]);
    }

    #[test]
    fn slices_stay_within_a_block() {
        let mut v = BlockVec::new(6);
        for i in 0..12u16 {
            v.push(i);
        }
        assert_eq!(v.slice(6, 3), &[6, 7, 8]);
        v.slice_mut(3, 3).copy_from_slice(&[9, 9, 9]);
        assert_eq!(v.slice(0, 6), &[0, 1, 2, 9, 9, 9]);
    }
}
