//! Data parallelism inside the stage systems.
//!
//! Stages run one after another (a single-threaded executor: the stages are chained, and the
//! multi-threaded executor costs about 30 us a run). Inside a stage, the per-particle systems
//! split their query over bevy's `ComputeTaskPool` with `par_iter_mut`. Every per-particle
//! update reads and writes only its own particle, so results do not depend on the number of
//! threads (checked by the determinism test).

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

/// Runs a per-particle closure over a query, in parallel or not as [`Parallelism`] says.
///
/// `for_each_particle!(query, parallelism, |item| body)`.
#[macro_export]
#[doc(hidden)]
macro_rules! __for_each_particle {
    ($q:expr, $par:expr, |$item:pat_param| $body:expr) => {
        if $par.parallel {
            $q.par_iter_mut().for_each(|$item| $body)
        } else {
            $q.iter_mut().for_each(|$item| $body)
        }
    };
}
pub use __for_each_particle as for_each_particle;
