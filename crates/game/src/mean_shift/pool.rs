//! Per-thread pools of scratch buffers: a fit's temporaries are taken from its thread's
//! pool and go back when dropped, so that a warm fit allocates only its result (a
//! scene's fit is a few microseconds, and a malloc-free pair per buffer is not free).

use std::cell::RefCell;
use std::ops::{Deref, DerefMut};

use super::kernel::Lanes;

/// Element types with a per-thread pool.
pub(crate) trait Pooled: Copy + 'static {
    /// A buffer from the pool (or a new one), empty.
    fn take() -> Vec<Self>;
    /// Returns a buffer to the pool.
    fn give(buffer: Vec<Self>);
}

macro_rules! pooled {
    ($($t:ty => $pool:ident),* $(,)?) => {
        std::thread_local! {
            $(static $pool: RefCell<Vec<Vec<$t>>> = const { RefCell::new(Vec::new()) };)*
        }
        $(impl Pooled for $t {
            fn take() -> Vec<Self> {
                let mut buffer = $pool.with(|pool| pool.borrow_mut().pop()).unwrap_or_default();
                buffer.clear();
                buffer
            }
            fn give(buffer: Vec<Self>) {
                $pool.with(|pool| pool.borrow_mut().push(buffer));
            }
        })*
    };
}

pooled!(f32 => F32S, u32 => U32S, usize => USIZES, (u32, f32) => SHARES, Lanes => LANE_ROWS);

/// A scratch vector from its thread's pool; back to the pool when dropped.
pub(crate) struct Scratch<T: Pooled>(Vec<T>);

impl<T: Pooled> Scratch<T> {
    /// `n` copies of `value`.
    #[inline(always)]
    pub(crate) fn filled(n: usize, value: T) -> Self {
        let mut buffer = T::take();
        buffer.resize(n, value);
        Self(buffer)
    }

    /// Empty, with room for `n`.
    #[inline(always)]
    pub(crate) fn with_capacity(n: usize) -> Self {
        let mut buffer = T::take();
        buffer.reserve(n);
        Self(buffer)
    }

    /// `0, 1, .., n - 1` (written in place: extending from a range is a loop of pushes).
    #[inline(always)]
    pub(crate) fn iota(n: usize) -> Self
    where
        T: From<u32> + Default,
    {
        let mut buffer = T::take();
        buffer.resize(n, T::default());
        for (i, v) in buffer.iter_mut().enumerate() {
            *v = T::from(i as u32);
        }
        Self(buffer)
    }

    /// The values of an iterator.
    #[inline(always)]
    pub(crate) fn from_iter(values: impl IntoIterator<Item = T>) -> Self {
        let mut buffer = T::take();
        buffer.extend(values);
        Self(buffer)
    }
}

impl<T: Pooled> Deref for Scratch<T> {
    type Target = Vec<T>;

    #[inline(always)]
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T: Pooled> DerefMut for Scratch<T> {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

impl<T: Pooled> Drop for Scratch<T> {
    fn drop(&mut self) {
        T::give(std::mem::take(&mut self.0));
    }
}

impl<'a, T: Pooled> IntoIterator for &'a Scratch<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;

    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}
