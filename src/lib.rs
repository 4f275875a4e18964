//! nutcracker: event-driven inelastic hard disks, equivalent LAMMPS/LIGGGHTS decks, and
//! a harness that compares them on vibrated granular mixtures (Brito & Soto 2009).
//!
//! Layers, bottom to top (README, "Layout"; checked by `tests/layers.rs`): [`base`] →
//! [`stats`] → [`scene`] → [`physics`] → [`engine`] (EDMD) → [`observe`] → [`engines`]
//! (DEM) → [`compare`] → [`plot`], [`report`] → [`run`], [`harness`] → the studies
//! ([`cost`], [`sweep`], [`reproduce`], [`bench`], [`soak`], [`calibrate`]).

pub mod base;
pub mod bench;
pub mod calibrate;
pub mod compare;
pub mod cost;
pub mod engine;
pub mod engines;
pub mod harness;
pub mod observe;
pub mod physics;
pub mod plot;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod scene;
pub mod soak;
pub mod stats;
pub mod sweep;

/// The stop flag, at the crate root for every loop that polls it.
pub use base::interrupt;

/// Version string written into every result's provenance.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
