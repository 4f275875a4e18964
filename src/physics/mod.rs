//! physics stage (in progress).
