//! What a distributed run needs of its transport: collective calls rooted at rank 0 and
//! pairwise exchanges. MPI provides it (`decomp::mpi`, the `mpi` cargo feature); a failure of
//! any rank ends every rank.

/// A transport failure: which rank, and what.
#[derive(Debug, thiserror::Error)]
#[error("rank {rank}: {what}")]
pub struct CommError {
    /// The rank that saw it.
    pub rank: usize,
    /// What went wrong.
    pub what: String,
}

/// The transport between the ranks of one run. Every call is collective (all ranks make it,
/// in the same order) except [`Comm::exchange`], which pairs with the peer's.
pub trait Comm: Send {
    /// This rank.
    fn rank(&self) -> usize;
    /// Ranks in the run.
    fn size(&self) -> usize;
    /// Rank 0's `bytes` to every rank (others pass any buffer; it is replaced).
    fn broadcast(&self, bytes: &mut Vec<u8>);
    /// Sends `send` to rank `to` and receives `recv.len()` values from rank `from` (the
    /// exchange of padding; `tag` tells the exchanges of one step apart).
    fn exchange(&self, send: &[f64], to: usize, recv: &mut [f64], from: usize, tag: i32);
    /// Every rank's `send` (any lengths), in rank order, on every rank.
    fn all_gather(&self, send: &[f64]) -> Vec<Vec<f64>>;
    /// Every rank's `send`, in rank order, on rank 0 (None elsewhere).
    fn gather(&self, send: &[f64]) -> Option<Vec<Vec<f64>>>;
    /// Ends every rank of the run with `code` (after a message naming this rank).
    fn abort(&self, code: i32) -> !;
}

/// The transport of this process, when it was started as one rank of several.
static INSTALLED: std::sync::Mutex<Option<Box<dyn Comm>>> = std::sync::Mutex::new(None);
/// This process's rank and the run's ranks (0 and 1 in a plain run).
static PLACE: std::sync::OnceLock<(usize, usize)> = std::sync::OnceLock::new();

/// Makes `comm` the transport of this process's run (once, at start-up).
pub fn install(comm: Box<dyn Comm>) {
    let _ = PLACE.set((comm.rank(), comm.size()));
    *INSTALLED.lock().unwrap_or_else(|e| e.into_inner()) = Some(comm);
}

/// The transport, for the one run that spreads over the ranks (None in a plain run).
pub fn take() -> Option<Box<dyn Comm>> {
    INSTALLED.lock().unwrap_or_else(|e| e.into_inner()).take()
}

/// This process's rank (0 in a plain run).
pub fn rank() -> usize {
    PLACE.get().map_or(0, |p| p.0)
}

/// Ranks of this process's run (1 in a plain run).
pub fn ranks() -> usize {
    PLACE.get().map_or(1, |p| p.1)
}

/// Ranks the MPI launcher started, from its environment (MPICH's and Open MPI's variables):
/// lets a build without MPI refuse rather than run the same simulation P times.
pub fn launched_ranks() -> usize {
    ["PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"]
        .iter()
        .find_map(|v| std::env::var(v).ok()?.parse().ok())
        .unwrap_or(1)
}

/// This process's rank as the MPI launcher numbered it (0 without a launcher).
pub fn launched_rank() -> usize {
    ["PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK"]
        .iter()
        .find_map(|v| std::env::var(v).ok()?.parse().ok())
        .unwrap_or(0)
}
