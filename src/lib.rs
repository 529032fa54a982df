//! rheoscope: red blood cell suspensions in shear flow with the immersed-boundary /
//! lattice-Boltzmann / finite-element model of Krüger, Gross, Raabe & Varnik (2013).
//!
//! Data flows one way through a time step (see [`scene`]): membrane and contact forces →
//! spread → collide and stream → velocity → interpolate → advect → health → observables.
//! [`fluid`] and [`membrane`] never see each other; only the coupling sees both.
#![warn(missing_docs)]
// `!(x > 0.0)` is how parameter checks reject NaN along with out-of-range values: keep it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

/// A raw pointer shared by the rayon workers of one parallel pass whose accesses never overlap
/// (each user says why at its `unsafe` blocks): the lattice sweeps, interpolation's output.
#[derive(Clone, Copy)]
pub(crate) struct SharedPtr<T>(pub(crate) *mut T);
// SAFETY: sharing the address is harmless; every dereference is the user's to justify.
unsafe impl<T> Send for SharedPtr<T> {}
unsafe impl<T> Sync for SharedPtr<T> {}

impl<T> SharedPtr<T> {
    /// Element `i` (a method, so that closures capture the whole `SharedPtr`, not its field).
    pub(crate) fn at(self, i: usize) -> *mut T {
        self.0.wrapping_add(i)
    }
}

/// `eprintln!` that ignores a closed or hung-up stderr instead of panicking: after a hang-up
/// the results must still be written.
#[macro_export]
macro_rules! note {
    ($($t:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stderr(), $($t)*);
    }};
}

pub mod bench;
pub mod check;
pub mod contact;
pub mod coupling;
pub mod decomp;
pub mod fluid;
pub mod headless;
pub mod io;
pub mod mem;
pub mod membrane;
pub mod observe;
pub mod preset;
pub mod runner;
pub mod scene;
pub mod stability_map;
pub mod study;
pub mod ui;
pub mod units;
