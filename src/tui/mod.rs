//! The capture terminal UI (ratatui + crossterm): the screen as data ([`view`]), drawn by
//! [`draw`], its keys in one table ([`keys`]), driven by the capture state machine in
//! [`crate::capture::machine`].

pub mod draw;
pub mod keys;
pub mod view;

pub use draw::draw;
