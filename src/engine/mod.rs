//! engine stage (in progress).
