//! The one integration-test binary: physics against known answers, full runs, scenes
//! and decks. Tests that need `lmp`/`liggghts` skip locally with a printed reason and
//! fail when `CI` is set.

mod cli;
mod common;
mod compare;
mod cost;
mod decks;
mod fn_length;
mod hard;
mod layers;
mod physics;
mod props;
mod reports;
mod runs;
mod scenes;
mod sweep;
