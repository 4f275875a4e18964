//! observe stage (in progress).
