//! compare stage (in progress).
