//! Bottom layer: state and I/O every stage shares, importing nothing else of the crate.
//!
//! - [`frame`]: [`Frame`], one snapshot of all disks (what every engine yields and every
//!   observer reads).
//! - [`init`]: the initial state of a scene, the same for the EDMD and the DEM decks.

pub mod frame;
pub mod init;

pub use frame::Frame;
