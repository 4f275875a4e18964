//! engine stage (in progress).

pub mod init;
