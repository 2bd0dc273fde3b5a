//! Animation (§5.2): poses on the segment hierarchy, the skin carried by the same zone interpolants as the morph, rest-state normalisation and a walk.

pub mod buckling;
pub mod gait;
pub mod pose;
pub mod rest;
pub mod walk;
pub mod weights;

pub use pose::{Pose, baked};
pub use weights::SkinWeights;
