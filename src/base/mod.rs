//! Bottom layer: state and I/O every stage shares, importing nothing else of the crate.
//!
//! - [`frame`]: [`Frame`], one snapshot of all disks (what every engine yields and every
//!   observer reads).

pub mod frame;

pub use frame::Frame;
