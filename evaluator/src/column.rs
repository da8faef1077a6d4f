//! [`Column`]: one column of a trajectory (its stamps, positions or packed quaternions) or a
//! scoring buffer, held in a `Vec`, or when it is large, in an anonymous memory mapping whose
//! expected part the kernel is asked to back with transparent huge pages.
//!
//! Why: the first write to a fresh 4 KiB page costs a page fault, and on this project's 2-core
//! VM those cost about 0.7 to 0.9 ms per MB (100 MB of 4 KiB pages touched in 70 to 98 ms by a
//! small C program, the same 100 MB in 2 MiB pages in 10 to 13 ms once the kernel has them
//! free). A 1,000,000-pose TUM file fills 57 MB of columns: `slamboard eval` took 24,700 page
//! faults on the benchmark's `rate` pair, and 5,500 with the columns mapped (README, "Speed
//! and memory", for the times). The allocator (mimalloc, built with `no_thp`) does not ask for
//! huge pages for all of its memory, which cost 15 to 20 MB of mostly empty 2 MiB pages; a
//! column asks for them only over the whole 2 MiB spans it expects to fill. Where the kernel's
//! THP setting is `never`, or off Linux, the advice does nothing and the mapping is as a `Vec`.

use std::fmt;
use std::marker::PhantomData;
use std::ops::{Deref, DerefMut};

use bytemuck::Pod;

/// Columns of at least this many bytes of capacity are mapped; smaller ones are `Vec`s.
const MAP_FROM: usize = 4 << 20;
/// The kernel's transparent huge page size on x86-64 and (4 KiB granule) aarch64.
const HUGE: usize = 2 << 20;

/// A growable column of plain values (`f64`, `[f64; 3]`, `u8`, nalgebra vectors).
pub(crate) enum Column<T: Pod> {
    Heap(Vec<T>),
    /// Values in the first `len` slots from byte `start` of an anonymous mapping (zeroed
    /// pages, mapped lazily): `start` is the first 2 MiB boundary in it, where huge pages can
    /// begin (the kernel maps a huge page only at an aligned address).
    Mapped {
        map: memmap2::MmapMut,
        start: usize,
        len: usize,
        values: PhantomData<T>,
    },
}

impl<T: Pod> Column<T> {
    /// An empty column with room for `cap` values (mapped, when that is large).
    pub(crate) fn with_capacity(cap: usize) -> Self {
        let bytes = cap.saturating_mul(size_of::<T>());
        if bytes >= MAP_FROM
            && let Ok(map) = memmap2::MmapMut::map_anon(bytes.saturating_add(HUGE))
        {
            let start = (HUGE - map.as_ptr().addr() % HUGE) % HUGE;
            return Self::Mapped {
                map,
                start,
                len: 0,
                values: PhantomData,
            };
        }
        Self::Heap(Vec::with_capacity(cap))
    }

    /// A column of `n` zero values (an all-zero `T`: [`Pod`] types are [`bytemuck::Zeroable`]),
    /// mapped and expected whole when large: scratch space that costs no copy and, on a
    /// mapping, no writes before its own.
    pub(crate) fn zeroed(n: usize) -> Self {
        let mut c = Self::with_capacity(n);
        match &mut c {
            Self::Mapped { len, .. } => *len = n,
            Self::Heap(v) => v.resize(n, T::zeroed()),
        }
        c.expect(n);
        c
    }

    /// Says that about `n` values will be written: a mapped column asks the kernel to back the
    /// whole 2 MiB spans of its first `n` slots with huge pages (best effort: the error of a
    /// kernel without THP is ignored, and its pages are 4 KiB).
    pub(crate) fn expect(&mut self, n: usize) {
        if let Self::Mapped { map, start, .. } = self {
            let bytes = n.saturating_mul(size_of::<T>()).min(map.len() - *start);
            let whole = bytes - bytes % HUGE;
            #[cfg(target_os = "linux")]
            if whole > 0 {
                let _ = map.advise_range(memmap2::Advice::HugePage, *start, whole);
            }
            #[cfg(not(target_os = "linux"))]
            let _ = whole;
        }
    }

    /// The mapped slots (written or not) and the number written, when mapped.
    fn slots_mut(&mut self) -> Option<(&mut [T], &mut usize)> {
        match self {
            Self::Mapped {
                map, start, len, ..
            } => {
                let room = map.len() - *start;
                let slots = &mut map[*start..*start + room - room % size_of::<T>()];
                Some((bytemuck::cast_slice_mut(slots), len))
            }
            Self::Heap(_) => None,
        }
    }

    /// Appends `value`.
    #[inline]
    pub(crate) fn push(&mut self, value: T) {
        match self {
            Self::Heap(v) => v.push(value),
            Self::Mapped {
                map, start, len, ..
            } if (*start + (*len + 1) * size_of::<T>()) <= map.len() => {
                let at = *start + *len * size_of::<T>();
                map[at..at + size_of::<T>()].copy_from_slice(bytemuck::bytes_of(&value));
                *len += 1;
            }
            Self::Mapped { .. } => self.extend_from_slice(std::slice::from_ref(&value)),
        }
    }

    /// Appends all of `values`. A mapped column that is full moves into a `Vec` (the parser
    /// maps room for as many poses as the file can hold, so this is for other callers).
    pub(crate) fn extend_from_slice(&mut self, values: &[T]) {
        match self.slots_mut() {
            Some((slots, len)) if slots.len() - *len >= values.len() => {
                slots[*len..*len + values.len()].copy_from_slice(values);
                *len += values.len();
            }
            Some(_) => {
                let mut v = Vec::with_capacity((self.len() + values.len()).max(self.len() * 2));
                v.extend_from_slice(self);
                v.extend_from_slice(values);
                *self = Self::Heap(v);
            }
            None => {
                if let Self::Heap(v) = self {
                    v.extend_from_slice(values);
                }
            }
        }
    }
}

impl<T: Pod> From<Vec<T>> for Column<T> {
    fn from(v: Vec<T>) -> Self {
        Self::Heap(v)
    }
}

impl<T: Pod> FromIterator<T> for Column<T> {
    fn from_iter<I: IntoIterator<Item = T>>(iter: I) -> Self {
        Self::Heap(iter.into_iter().collect())
    }
}

impl<T: Pod> Default for Column<T> {
    fn default() -> Self {
        Self::Heap(Vec::new())
    }
}

impl<T: Pod> Deref for Column<T> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        match self {
            Self::Heap(v) => v,
            Self::Mapped {
                map, start, len, ..
            } => bytemuck::cast_slice(&map[*start..*start + len * size_of::<T>()]),
        }
    }
}

impl<T: Pod> DerefMut for Column<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        match self {
            Self::Heap(v) => v,
            Self::Mapped {
                map, start, len, ..
            } => bytemuck::cast_slice_mut(&mut map[*start..*start + *len * size_of::<T>()]),
        }
    }
}

impl<T: Pod> Clone for Column<T> {
    fn clone(&self) -> Self {
        Self::Heap(self.to_vec())
    }
}

impl<T: Pod + PartialEq> PartialEq for Column<T> {
    fn eq(&self, other: &Self) -> bool {
        self[..] == other[..]
    }
}

impl<T: Pod + fmt::Debug> fmt::Debug for Column<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values that differ from their neighbours and from zero.
    fn value(i: usize) -> [f64; 3] {
        let x = i as f64;
        [x + 0.5, -x, x * 1e-3]
    }

    #[test]
    fn a_large_column_is_mapped_and_reads_back_as_a_vec_of_the_same_values() {
        let cap = MAP_FROM / size_of::<[f64; 3]>() + 1;
        let mut column = Column::with_capacity(cap);
        assert!(matches!(column, Column::Mapped { .. }));
        column.expect(cap);
        let mut want = Vec::new();
        for i in 0..cap / 2 {
            column.push(value(i));
            want.push(value(i));
        }
        let more: Vec<[f64; 3]> = (cap / 2..cap).map(value).collect();
        column.extend_from_slice(&more);
        want.extend_from_slice(&more);
        assert!(matches!(column, Column::Mapped { .. }), "full, not over");
        assert_eq!(&column[..], &want[..]);
        column[7] = [1.0, 2.0, 3.0];
        want[7] = [1.0, 2.0, 3.0];
        assert_eq!(column, Column::from(want.clone()));
        assert_eq!(column.clone(), column);
        // Past its room (at least `cap`: the mapping has up to 2 MiB more, for the alignment)
        // a mapped column moves into a Vec and goes on.
        let mut i = cap;
        while matches!(column, Column::Mapped { .. }) {
            assert!(
                i <= cap + HUGE / size_of::<[f64; 3]>(),
                "no room beyond the mapping"
            );
            column.push(value(i));
            want.push(value(i));
            i += 1;
        }
        column.extend_from_slice(&[value(i), value(i + 1)]);
        want.extend([value(i), value(i + 1)]);
        assert_eq!(&column[..], &want[..]);
    }

    #[test]
    fn a_small_column_is_a_vec_and_shows_as_a_list() {
        let mut column: Column<u8> = Column::with_capacity(10);
        assert!(matches!(column, Column::Heap(_)));
        column.expect(10);
        column.extend_from_slice(&[1, 2]);
        column.push(3);
        assert_eq!(&column[..], &[1, 2, 3]);
        assert_eq!(format!("{column:?}"), "[1, 2, 3]");
        assert_eq!(Column::<u8>::default().len(), 0);
        assert_eq!((1..4u8).collect::<Column<u8>>(), column);
    }

    #[test]
    fn zeroed_scratch_has_its_length_at_once_large_or_small() {
        for n in [3, MAP_FROM / 8 + 5] {
            let mut scratch = Column::<f64>::zeroed(n);
            assert_eq!(scratch.len(), n);
            assert!(scratch.iter().all(|&x| x == 0.0));
            scratch[n - 1] = 4.0;
            assert_eq!(scratch[n - 1], 4.0);
            assert_eq!(matches!(scratch, Column::Mapped { .. }), n * 8 >= MAP_FROM);
        }
    }
}
