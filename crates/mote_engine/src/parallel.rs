//! Data parallelism inside the stage systems.
//!
//! Stages run one after another (a single-threaded executor: the stages are chained, and the
//! multi-threaded executor costs about 30 us a run). Inside a stage, the per-particle systems
//! walk their query table by table as contiguous component slices ([`for_each_table`]), cut
//! into one piece per thread of bevy's `ComputeTaskPool` when [`Parallelism::parallel`] is set
//! ([`par_for_slices`]); each piece is a plain loop over arrays, like a struct-of-arrays
//! kernel. Every per-particle update
//! reads and writes only its own particle, so results do not depend on the number of threads
//! (checked by the determinism test).
//!
//! # Change detection
//!
//! Mote's own stages rewrite the state of every particle every step, so a change tick set by
//! them would say nothing (`Changed<Position>` would match every particle on every step) and
//! costs a 4-byte store per component per particle per pass. The built-in stage systems
//! therefore write through `bypass_change_detection` (the column kernels, spring networks,
//! mutual gravity and attractors, collider kills, the substeps' restore): for the particle
//! components ([`Position`](crate::Position), [`PreviousPosition`](crate::PreviousPosition),
//! [`Velocity`](crate::Velocity), [`Force`](crate::Force), [`Age`](crate::Age)) `Changed<T>`
//! means *changed by something other than Mote's stages*: the game, a user system, a hot
//! reload's conversion. `Added<T>` is unaffected. A renderer that wants every moved particle
//! reads them all (they all move).

use bevy_ecs::prelude::*;
use bevy_tasks::{ComputeTaskPool, TaskPoolBuilder};

/// Whether per-particle systems split their work over the compute pool.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Parallelism {
    /// `true`: `par_iter_mut` over the compute pool; `false`: one thread, plain iteration.
    pub parallel: bool,
}

impl Default for Parallelism {
    fn default() -> Self {
        Self { parallel: true }
    }
}

/// Makes sure bevy's compute pool exists, sized to every core, and returns its thread count.
/// The first initialisation in a process wins (a Bevy app may have sized it already).
pub fn init_compute_pool() -> usize {
    ComputeTaskPool::get_or_init(|| {
        let n = std::thread::available_parallelism().map_or(1, usize::from);
        TaskPoolBuilder::new()
            .num_threads(n)
            .thread_name("mote compute".into())
            .build()
    })
    .thread_num()
}

/// Slices (or tuples of slices of equal length) that can be cut in two: what
/// [`par_for_slices`] splits across threads.
pub trait SplitSlices: Sized + Send {
    /// Common length.
    fn len(&self) -> usize;
    /// Whether empty.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Splits every slice at `mid`.
    fn split_at(self, mid: usize) -> (Self, Self);
}

impl<T: Send> SplitSlices for &mut [T] {
    fn len(&self) -> usize {
        <[T]>::len(self)
    }
    fn split_at(self, mid: usize) -> (Self, Self) {
        self.split_at_mut(mid)
    }
}

impl<T: Sync> SplitSlices for &[T] {
    fn len(&self) -> usize {
        <[T]>::len(self)
    }
    fn split_at(self, mid: usize) -> (Self, Self) {
        <[T]>::split_at(self, mid)
    }
}

macro_rules! impl_split_tuple {
    ($($name:ident $idx:tt),+) => {
        impl<$($name: SplitSlices),+> SplitSlices for ($($name,)+) {
            fn len(&self) -> usize {
                self.0.len()
            }
            #[allow(non_snake_case)]
            fn split_at(self, mid: usize) -> (Self, Self) {
                $(let $name = self.$idx.split_at(mid);)+
                (($($name.0,)+), ($($name.1,)+))
            }
        }
    };
}
impl_split_tuple!(A 0, B 1);
impl_split_tuple!(A 0, B 1, C 2);
impl_split_tuple!(A 0, B 1, C 2, D 3);
impl_split_tuple!(A 0, B 1, C 2, D 3, E 4);
impl_split_tuple!(A 0, B 1, C 2, D 3, E 4, F 5);

/// Fewest particles worth a task of their own.
pub const MIN_PARTICLES_PER_TASK: usize = 4096;

/// Runs `f` over `data` (equal-length slices of one table's components), cut into one piece
/// per compute-pool thread when `parallel` and the table is large enough; otherwise on this
/// thread. Each piece is a plain loop over arrays.
pub fn par_for_slices<S: SplitSlices>(parallel: bool, data: S, f: impl Fn(S) + Send + Sync) {
    let threads = if parallel {
        ComputeTaskPool::get().thread_num()
    } else {
        1
    };
    let len = data.len();
    if threads <= 1 || len < 2 * MIN_PARTICLES_PER_TASK {
        f(data);
        return;
    }
    let pieces = threads.min(len / MIN_PARTICLES_PER_TASK);
    let chunk = len.div_ceil(pieces);
    let f = &f;
    ComputeTaskPool::get().scope(|scope| {
        let mut rest = data;
        while rest.len() > chunk {
            let (head, tail) = rest.split_at(chunk);
            scope.spawn(async move { f(head) });
            rest = tail;
        }
        f(rest);
    });
}

/// Runs a closure over each table of a dense particle query as contiguous component slices:
/// `for_each_table!(query, |(forces, velocities, ...)| body)`. Mote's particle components
/// are table-stored, so its queries are always dense. (Mote splits each table over threads
/// itself with [`par_for_slices`]: bevy 0.20.1's `contiguous_par_iter_mut` trips a debug
/// assertion when it splits a table.)
#[macro_export]
#[doc(hidden)]
macro_rules! __for_each_table {
    ($q:expr, |$item:pat_param| $body:expr) => {
        $q.contiguous_iter_mut()
            .expect("particle components are table-stored, so particle queries are dense")
            .for_each(|$item| $body)
    };
}
pub use __for_each_table as for_each_table;

/// Calls `f(effect, range)` for each maximal run of equal [`EffectId`](crate::EffectId)s in
/// `effects`, in order. Within a table, the particles of one effect are mostly contiguous
/// (they are spawned together, and a despawn moves only the table's last row into the hole),
/// so a stage looks its effect's data up once per run and runs a kernel specialised for that
/// effect over the run's slices, instead of a lookup and a `match` per particle.
#[inline]
pub fn for_each_run(
    effects: &[crate::EffectId],
    mut f: impl FnMut(crate::EffectId, std::ops::Range<usize>),
) {
    let mut start = 0;
    while let Some(&first) = effects.get(start) {
        // 32 ids per test (a branch-free, vectorised compare); the run's end is then found in
        // the block where an id differs.
        let mut len = 0;
        for block in effects[start..].chunks(32) {
            if block.iter().fold(true, |all, e| all & (*e == first)) {
                len += block.len();
            } else {
                len += block
                    .iter()
                    .position(|e| *e != first)
                    .unwrap_or(block.len());
                break;
            }
        }
        f(first, start..start + len);
        start += len;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EffectId;

    /// Every split of ids into runs, across the 32-id blocks: each run is maximal, in order,
    /// and together they cover the slice.
    #[test]
    fn runs_are_maximal_and_cover_the_ids() {
        for pattern in [
            vec![(0u32, 1usize)],
            vec![(3, 31), (4, 1), (3, 40)],
            vec![(1, 32), (2, 32), (1, 64)],
            vec![(5, 100), (6, 3), (5, 1), (7, 33)],
        ] {
            let ids: Vec<EffectId> = pattern
                .iter()
                .flat_map(|&(e, n)| std::iter::repeat_n(EffectId(e), n))
                .collect();
            let mut runs = Vec::new();
            for_each_run(&ids, |e, r| runs.push((e.0, r.len())));
            assert_eq!(runs, pattern);
        }
        for_each_run(&[], |_, _| panic!("no run in an empty slice"));
    }
}
