//! The capture workflow (the barn side of canter): a journaled session walking the marker
//! or tape protocol ([`session`], [`journal`]), a check of each point against the others
//! as it is taken ([`predict`]), and the morph and report run in the background after
//! each capture ([`worker`]); the screen's state machine over all of them ([`machine`]),
//! and the files a finished session leaves ([`outputs`]).

pub mod journal;
pub mod machine;
pub mod outputs;
pub mod predict;
pub mod session;
pub mod source;
pub mod worker;
