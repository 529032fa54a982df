//! The bandwidth probe: memory access patterns of the sweep without its arithmetic, on a
//! lattice's own storage, so that the benchmark can say what fraction of the attainable
//! bandwidth the kernel reaches.

use super::*;

/// An access pattern of the probe.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Pattern {
    /// Each population's row in turn, read, scaled and written back: the access order of the
    /// kernel's data, the figure `bandwidth_gbs` reports.
    Rows,
    /// The 19 populations advancing together, 8 nodes at a time (19 concurrent read–write
    /// streams, as in the sweep).
    Streams,
    /// The whole storage as one array, read, scaled and written back in place.
    Rmw,
    /// Half the storage copied onto the other half with non-temporal stores (no read for
    /// ownership; x86-64 with AVX only).
    CopyNt,
}

impl Pattern {
    /// Every pattern this machine can run.
    pub(crate) fn all() -> Vec<Pattern> {
        let mut v = vec![Pattern::Rows, Pattern::Streams, Pattern::Rmw];
        if nt_available() {
            v.push(Pattern::CopyNt);
        }
        v
    }

    /// The name in `bench lbm`'s report.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Pattern::Rows => "rows",
            Pattern::Streams => "streams",
            Pattern::Rmw => "rmw",
            Pattern::CopyNt => "copy_nt",
        }
    }

    /// Bytes that one pass moves between memory and the core (reads plus writes).
    pub(crate) fn bytes<T: Real>(self, lat: &mut Lattice<T>) -> f64 {
        let size = std::mem::size_of::<T>() as f64;
        let nz = lat.nz();
        let (store, g) = lat.storage_mut();
        match self {
            Pattern::Rows | Pattern::Streams => 2.0 * 19.0 * (g.nx * g.ny * nz) as f64 * size,
            Pattern::Rmw => 2.0 * store.len() as f64 * size,
            Pattern::CopyNt => 2.0 * 8.0 * nt_half(store.len() * size as usize / 8) as f64,
        }
    }

    /// One pass over the lattice's storage in the current rayon pool. `s` is 1 (passed at run
    /// time so that the compiler cannot drop the work); the values stay what they were.
    pub(crate) fn run<T: Real>(self, lat: &mut Lattice<T>, s: f64) {
        let nz = lat.nz();
        let (store, g) = lat.storage_mut();
        let (nx, ny, stride) = (g.nx, g.ny, g.stride);
        let base = SharedPtr(store.as_mut_ptr());
        match self {
            Pattern::Rows => (0..nz).into_par_iter().for_each(move |kz| {
                let base = base;
                for j in 0..ny {
                    let row = nx * (j + ny * (kz + 1));
                    for q in 0..19 {
                        // SAFETY: disjoint rows per task, inside the storage.
                        let r = unsafe {
                            std::slice::from_raw_parts_mut(base.0.add(q * stride + row), nx)
                        };
                        for v in r.iter_mut() {
                            *v = T::put(v.get() * s);
                        }
                    }
                }
            }),
            Pattern::Streams => (0..nz).into_par_iter().for_each(move |kz| {
                let base = base;
                for j in 0..ny {
                    let row = nx * (j + ny * (kz + 1));
                    let mut i = 0;
                    // SAFETY (both loops): disjoint rows per task, inside the storage.
                    while i + 8 <= nx {
                        for q in 0..19 {
                            let p = unsafe { base.0.add(q * stride + row + i) };
                            for l in 0..8 {
                                unsafe { *p.add(l) = T::put((*p.add(l)).get() * s) };
                            }
                        }
                        i += 8;
                    }
                    for q in 0..19 {
                        for x in i..nx {
                            let p = unsafe { base.0.add(q * stride + row + x) };
                            unsafe { *p = T::put((*p).get() * s) };
                        }
                    }
                }
            }),
            Pattern::Rmw => {
                // SAFETY: reinterpreting plain floats as f64 words (the probe's values are
                // zeros; the bits are what matter).
                let (head, words, tail) = unsafe { store.align_to_mut::<f64>() };
                debug_assert!(head.is_empty() && tail.len() < 2);
                words.par_chunks_mut(1 << 15).for_each(|c| {
                    for v in c.iter_mut() {
                        *v *= s;
                    }
                });
            }
            Pattern::CopyNt => {
                // SAFETY: as for `Rmw`.
                let (_, words, _) = unsafe { store.align_to_mut::<f64>() };
                let half = nt_half(words.len());
                let (src, rest) = words.split_at_mut(half);
                let dst = &mut rest[..half];
                dst.par_chunks_mut(1 << 15)
                    .zip(src.par_chunks(1 << 15))
                    .for_each(|(d, s)| copy_nt(s, d));
            }
        }
    }
}

/// Words copied by `CopyNt` out of `words`: half, cut at a 4 KiB boundary, so that every chunk
/// of the destination is 32-byte aligned as the streaming store needs (the storage starts
/// 64-byte aligned).
fn nt_half(words: usize) -> usize {
    words / 2 / 512 * 512
}

fn nt_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dst = src` with non-temporal stores; `dst` starts 32-byte aligned.
fn copy_nt(src: &[f64], dst: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if nt_available() {
        // SAFETY: AVX is present; the destination is aligned (see the caller).
        unsafe { copy_nt_avx(src, dst) };
        return;
    }
    dst.copy_from_slice(src);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn copy_nt_avx(src: &[f64], dst: &mut [f64]) {
    use std::arch::x86_64::{_mm256_loadu_pd, _mm256_stream_pd, _mm_sfence};
    let n = src.len().min(dst.len());
    debug_assert_eq!(dst.as_ptr() as usize % 32, 0);
    let mut i = 0;
    while i + 4 <= n {
        // SAFETY: i + 4 <= n, within both slices.
        unsafe {
            _mm256_stream_pd(
                dst.as_mut_ptr().add(i),
                _mm256_loadu_pd(src.as_ptr().add(i)),
            )
        };
        i += 4;
    }
    dst[i..n].copy_from_slice(&src[i..n]);
    _mm_sfence();
}
