//! engines stage (in progress).
