//! [`Comm`] over MPI (rsmpi on the system's MPI library; the `mpi` cargo feature).

use mpi::datatype::PartitionMut;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;

use super::Comm;

/// The world communicator of an initialised MPI (the universe finalises MPI when dropped).
pub struct Mpi {
    _universe: mpi::environment::Universe,
    world: SimpleCommunicator,
}

impl Mpi {
    /// Initialises MPI for calls from one thread at a time (the solver's); None when it was
    /// initialised already or cannot be.
    pub fn init() -> Option<Mpi> {
        let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Serialized)?;
        let world = universe.world();
        Some(Mpi {
            _universe: universe,
            world,
        })
    }
}

// SAFETY: MPI was initialised for serialised calls from any thread; the run makes its calls
// from one thread at a time (the solver's, or the main thread before and after it).
unsafe impl Send for Mpi {}

/// Displacements of `counts` laid end to end.
fn displs(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |at, &n| {
            let d = *at;
            *at += n;
            Some(d)
        })
        .collect()
}

/// Cuts `all` into the parts of `counts`.
fn split(all: Vec<f64>, counts: &[Count]) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(counts.len());
    let mut at = 0;
    for &n in counts {
        out.push(all[at..at + n as usize].to_vec());
        at += n as usize;
    }
    out
}

impl Comm for Mpi {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn broadcast(&self, bytes: &mut Vec<u8>) {
        let root = self.world.process_at_rank(0);
        let mut n = bytes.len() as u64;
        root.broadcast_into(&mut n);
        bytes.resize(n as usize, 0);
        root.broadcast_into(&mut bytes[..]);
    }

    fn exchange(&self, send: &[f64], to: usize, recv: &mut [f64], from: usize, tag: i32) {
        let (dst, src) = (
            self.world.process_at_rank(to as i32),
            self.world.process_at_rank(from as i32),
        );
        mpi::point_to_point::send_receive_into_with_tags(send, &dst, tag, recv, &src, tag);
    }

    fn all_gather(&self, send: &[f64]) -> Vec<Vec<f64>> {
        let mut counts = vec![0 as Count; self.size()];
        self.world
            .all_gather_into(&(send.len() as Count), &mut counts[..]);
        let d = displs(&counts);
        let mut all = vec![0.0; counts.iter().map(|&c| c as usize).sum()];
        {
            let mut part = PartitionMut::new(&mut all[..], &counts[..], &d[..]);
            self.world.all_gather_varcount_into(send, &mut part);
        }
        split(all, &counts)
    }

    fn gather(&self, send: &[f64]) -> Option<Vec<Vec<f64>>> {
        let root = self.world.process_at_rank(0);
        let n = send.len() as Count;
        if self.rank() != 0 {
            root.gather_into(&n);
            root.gather_varcount_into(send);
            return None;
        }
        let mut counts = vec![0 as Count; self.size()];
        root.gather_into_root(&n, &mut counts[..]);
        let d = displs(&counts);
        let mut all = vec![0.0; counts.iter().map(|&c| c as usize).sum()];
        {
            let mut part = PartitionMut::new(&mut all[..], &counts[..], &d[..]);
            root.gather_varcount_into_root(send, &mut part);
        }
        Some(split(all, &counts))
    }

    fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

/// A panic on any rank ends every rank (MPI_Abort) after the message, which names the rank:
/// the others would otherwise wait for it for ever.
pub fn on_panic_abort() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let rank = super::comm::rank();
        note!(
            "rank {rank} of {}: stopping every rank",
            super::comm::ranks()
        );
        previous(info);
        // SAFETY: MPI is initialised (the hook is set after it) and MPI_Abort may be called
        // from any thread; it does not return.
        unsafe {
            mpi::ffi::MPI_Abort(mpi::ffi::RSMPI_COMM_WORLD, 70);
        }
    }));
}
