//! The storage of a volume's voxels: an immutable slice that is either a
//! `Vec` of voxcast's own or memory another object owns (a NumPy array
//! passed from Python), so that a caller's buffer renders without a copy.
//!
//! Hand-written rather than a crate's: what is needed is a typed, shared,
//! read-only slice whose owner may be any type (`bytes::Bytes` has an owner
//! but holds bytes only, and casting them back to u16 or f32 would need
//! their alignment checked on every use).

use std::any::Any;
use std::fmt;
use std::ops::Deref;
use std::sync::Arc;

/// A read-only run of voxels of one type, cheap to clone (clones share it).
pub struct VoxelData<T> {
    /// The first voxel, valid for `len` voxels while `owner` lives.
    start: *const T,
    len: usize,
    /// Keeps the memory alive: an `Arc`'d `Vec<T>`, or the caller's object.
    owner: Arc<dyn Any + Send + Sync>,
}

// SAFETY: the voxels are never written through a `VoxelData`, and the owner
// that keeps them alive is itself Send + Sync.
unsafe impl<T: Sync> Send for VoxelData<T> {}
// SAFETY: as for Send: shared references only read.
unsafe impl<T: Sync> Sync for VoxelData<T> {}

impl<T: Send + Sync + 'static> VoxelData<T> {
    /// Voxels in memory that `owner` keeps alive.
    ///
    /// # Safety
    ///
    /// `start` must point at `len` initialised, aligned values of `T` that
    /// stay valid, and are not written, as long as `owner` lives.
    pub unsafe fn borrowed_from(
        start: *const T,
        len: usize,
        owner: Arc<dyn Any + Send + Sync>,
    ) -> Self {
        VoxelData { start, len, owner }
    }

    /// The voxels as a `Vec`: without a copy where they are a `Vec` no one
    /// else shares, else copied.
    pub fn into_vec(self) -> Vec<T>
    where
        T: Clone,
    {
        let (start, len) = (self.start, self.len);
        let owner: Arc<dyn Any + Send + Sync> = match self.owner.downcast::<Vec<T>>() {
            Ok(vec) if vec.as_ptr() == start && vec.len() == len => match Arc::try_unwrap(vec) {
                Ok(vec) => return vec,
                Err(shared) => shared,
            },
            Ok(vec) => vec,
            Err(owner) => owner,
        };
        // SAFETY: as in `deref`: `owner` keeps the memory alive while it is copied.
        let copied = unsafe { std::slice::from_raw_parts(start, len) }.to_vec();
        drop(owner);
        copied
    }
}

impl<T: Send + Sync + 'static> From<Vec<T>> for VoxelData<T> {
    fn from(voxels: Vec<T>) -> Self {
        let (start, len) = (voxels.as_ptr(), voxels.len());
        // Moving the Vec into the Arc moves its header, not its buffer.
        VoxelData {
            start,
            len,
            owner: Arc::new(voxels),
        }
    }
}

impl<T: Send + Sync + 'static> FromIterator<T> for VoxelData<T> {
    fn from_iter<I: IntoIterator<Item = T>>(voxels: I) -> Self {
        voxels.into_iter().collect::<Vec<T>>().into()
    }
}

impl<T> Deref for VoxelData<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        // SAFETY: `start` and `len` describe memory the owner keeps alive
        // and unwritten (`From<Vec>`, or `borrowed_from`'s contract).
        unsafe { std::slice::from_raw_parts(self.start, self.len) }
    }
}

impl<T> Clone for VoxelData<T> {
    fn clone(&self) -> Self {
        VoxelData {
            start: self.start,
            len: self.len,
            owner: self.owner.clone(),
        }
    }
}

impl<T: PartialEq> PartialEq for VoxelData<T> {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl<T: fmt::Debug> fmt::Debug for VoxelData<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        (**self).fmt(f)
    }
}

#[cfg(test)]
mod tests {
    use super::VoxelData;
    use std::sync::Arc;

    #[test]
    fn a_vec_comes_back_without_a_copy_unless_shared() {
        let vec = vec![1u16, 2, 3];
        let start = vec.as_ptr();
        let data = VoxelData::from(vec);
        assert_eq!(&*data, &[1, 2, 3]);
        let copied = data.clone().into_vec();
        assert_ne!(copied.as_ptr(), start, "shared: a copy");
        let taken = data.into_vec();
        assert_eq!(taken.as_ptr(), start, "alone: the same buffer");
    }

    #[test]
    fn borrowed_memory_reads_as_its_owner_holds_it() {
        let owner = Arc::new(vec![0.5f32, 1.5]);
        // SAFETY: the Arc keeps the Vec alive and no one writes it.
        let data = unsafe { VoxelData::borrowed_from(owner.as_ptr(), 2, owner.clone()) };
        assert_eq!(data.as_ptr(), owner.as_ptr(), "no copy");
        assert_eq!(data.into_vec(), vec![0.5, 1.5]);
    }
}
