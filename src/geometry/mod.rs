//! Geometry kernels shared by every stage: triangle meshes and their topology, parametric
//! shapes generated from the anatomical spec, a bounding-volume hierarchy for ray and
//! closest-point queries, and implicit surfaces polygonized into the skin.
//!
//! Everything here is pure: no IO, f64, metres, in whatever frame the caller names.

pub mod bvh;
pub mod distance;
pub mod implicit;
pub mod mesh;
pub mod shapes;

pub use bvh::{Bvh, ClosestPoint, RayHit};
pub use mesh::{MeshTopology, TriMesh};
