//! The shared-memory bridge between the `plant` process and a `controller-node` process.
//!
//! Not built yet: the message types and iceoryx2 endpoints arrive with the bridge issue.
//! The crate exists so the workspace layout of shared/notes/design.md holds from the start.
#![forbid(unsafe_code)]
