//! # Mote
//!
//! A particle engine on `bevy_ecs`. Particles are entities; each fixed step runs the stages of
//! [`MoteSystems`] in one order (emit, clear forces, accumulate forces, advect, integrate,
//! collide, lifecycle); effects are described in RON presets.
//!
//! ```
//! use mote::prelude::*;
//!
//! let mut sim = Simulation::new(StepConfig::default()).unwrap();
//! sim.spawn_effect(mote::preset::fountain()).unwrap();
//! // In the game loop: feed the frame time, render with the interpolation factor.
//! let frame = sim.advance(1.0 / 144.0).unwrap();
//! assert!(frame.alpha >= 0.0 && frame.alpha < 1.0);
//! ```
//!
//! This crate is the facade: it re-exports the engine ([`mote_engine`]) at its root and the
//! preset loader as [`preset`].

pub use mote_engine::*;

/// RON presets: parsing, validation with `file:line:col`, the built-in fountain.
pub use mote_preset as preset;

/// The README's Rust examples, compiled and run as doctests (`cargo test --doc -p mote`), so
/// that the code a reader copies from it builds and runs.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

/// The names most programs need.
pub mod prelude {
    pub use mote_engine::{
        Age, Anchor, ColliderSettings, EffectId, EffectSettings, EmitterSettings, FieldSettings,
        FieldTerm, Force, ForceSettings, FrameReport, Integrator, Lifetime, Mass, MoteSystems,
        ParticleId, Position, PreviousPosition, Shape, SimClock, Simulation, SolverSettings, Span,
        Spring, SpringNetwork, StepConfig, Substeps, Vec3, Velocity,
    };
    pub use mote_preset::{load_preset, parse_preset};
}
