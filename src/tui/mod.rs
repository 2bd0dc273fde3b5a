//! The capture terminal UI (ratatui + crossterm): the screen as data ([`view`]), drawn by
//! [`draw`], driven by the capture loop in [`crate::capture`].

pub mod draw;
pub mod view;

pub use draw::draw;
