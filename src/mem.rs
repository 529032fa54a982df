//! Fallible allocation of the large buffers (lattice, force field, vertex arrays, snapshot
//! datasets): a request the system cannot meet is an [`AllocError`] naming what and how much,
//! never the process abort of `vec![…]`.

use std::alloc::Layout;
use std::collections::TryReserveError;

/// A large buffer could not be had.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("not enough memory for the {what}: {} needed ({}); use a smaller box.size, fewer cells, or fluid.precision = \"f32\"", self::bytes(*.bytes), .cause)]
pub struct AllocError {
    /// What the buffer was for.
    pub what: String,
    /// Bytes asked for (saturated at `u64::MAX` when the count itself overflows).
    pub bytes: u64,
    /// Why it failed, in words.
    pub cause: String,
}

impl AllocError {
    fn new(what: &str, bytes: u64, cause: &str) -> AllocError {
        AllocError {
            what: what.to_string(),
            bytes,
            cause: cause.to_string(),
        }
    }
}

/// Bytes as a short human figure: `512 B`, `3.2 MB`, `9.73 TB` (decimal units).
pub fn bytes(b: u64) -> String {
    let b = b as f64;
    let units = [("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)];
    for (name, size) in units {
        if b >= size {
            return format!("{:.3} {name}", b / size);
        }
    }
    format!("{b} B")
}

/// The byte size of `n` values of `T`, if it fits in memory at all.
fn size_of_n<T>(n: usize) -> Option<usize> {
    n.checked_mul(std::mem::size_of::<T>())
        .filter(|&b| b <= isize::MAX as usize)
}

/// Element types whose all-zero bit pattern is the value zero (floats and integers).
///
/// # Safety
/// Implementors must be plain data for which every zero byte pattern is a valid value.
pub unsafe trait Zeroable: Copy {}
// SAFETY: 0.0, 0 and arrays of them are all-zero bit patterns.
unsafe impl Zeroable for f64 {}
unsafe impl Zeroable for f32 {}
unsafe impl Zeroable for u64 {}
unsafe impl Zeroable for u8 {}
unsafe impl<T: Zeroable, const N: usize> Zeroable for [T; N] {}

/// `n` zeros of `T`, or an error naming `what`. The pages are zeroed lazily by the system
/// (as `vec![0; n]` does), so a caller can still advise huge pages before touching them.
pub fn zeroed<T: Zeroable>(n: usize, what: &str) -> Result<Vec<T>, AllocError> {
    let Some(size) = size_of_n::<T>(n) else {
        return Err(AllocError::new(
            what,
            u64::MAX,
            "more than the address space",
        ));
    };
    if n == 0 || size == 0 {
        return Ok(Vec::new());
    }
    let layout = Layout::array::<T>(n)
        .map_err(|_| AllocError::new(what, size as u64, "more than the address space"))?;
    // SAFETY: the layout has a non-zero size; a null result is handled.
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) } as *mut T;
    if ptr.is_null() {
        return Err(AllocError::new(
            what,
            size as u64,
            "the system refused the allocation",
        ));
    }
    // SAFETY: allocated by the global allocator with the layout of `[T; n]`, and every zero
    // byte pattern is a valid `T` (Zeroable), so all `n` elements are initialised.
    Ok(unsafe { Vec::from_raw_parts(ptr, n, n) })
}

/// An empty vector with room for `n` values of `T`, or an error naming `what`.
pub fn with_capacity<T>(n: usize, what: &str) -> Result<Vec<T>, AllocError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|e: TryReserveError| {
        let size = size_of_n::<T>(n).map_or(u64::MAX, |s| s as u64);
        AllocError::new(what, size, &e.to_string())
    })?;
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_requests_are_zeros_and_huge_ones_are_errors() {
        let v: Vec<f64> = zeroed(1000, "test").unwrap();
        assert!(v.len() == 1000 && v.iter().all(|&x| x == 0.0));
        let t: Vec<[f64; 3]> = zeroed(10, "test").unwrap();
        assert_eq!(t[9], [0.0; 3]);
        // 2^61 doubles overflow isize; 2^56 of them (576 PB) no system grants.
        let e = zeroed::<f64>(1 << 61, "lattice").unwrap_err();
        assert!(e.to_string().contains("lattice"), "{e}");
        let e = zeroed::<f64>(1 << 56, "lattice").unwrap_err();
        assert_eq!(e.bytes, 8 << 56, "{e}");
        assert!(with_capacity::<u64>(1 << 58, "buffer").is_err());
        assert_eq!(bytes(9_732_866_114_176), "9.733 TB");
        assert_eq!(bytes(512), "512 B");
    }
}
