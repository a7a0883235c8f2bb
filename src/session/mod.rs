//! The manipulation session: the loop of the paper's Fig 11, its commands, snapshots and events.

pub mod mask_file;
