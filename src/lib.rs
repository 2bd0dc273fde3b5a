//! canter: anatomically layered, animatable 3D horses from a handful of measurements.
//!
//! It follows Simmons, Wilhelms and Van Gelder, "Model-based Reconstruction for Creature
//! Animation" (SIGGRAPH 2002): a canonical creature built in layers (segments, bones,
//! muscles, tissue, skin) from a human-editable spec ([`spec`], [`canonical`]), stored as
//! glTF ([`glb`]), and looked at with a software renderer ([`render`]).
//!
//! Units are metres and the world frame is glTF's: +Y up, +Z toward the head, +X to the
//! horse's left, ground at y = 0 in the standing pose.

#![warn(missing_docs)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod anim;
pub mod bounded;
pub mod bundled;
pub mod canonical;
pub mod capture;
pub mod cli;
pub mod clip;
pub mod digitizer;
pub mod export;
pub mod geometry;
pub mod glb;
pub mod input;
pub mod measure;
pub mod model;
pub mod morph;
pub mod output;
pub mod protocol;
pub mod rbf;
pub mod render;
pub mod report;
pub mod scene;
pub mod spec;
pub mod synth;
pub mod tui;
pub mod weight;
