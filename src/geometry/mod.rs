//! Geometry kernels shared by every stage: triangle meshes and their topology, parametric
//! shapes generated from the anatomical spec, a bounding-volume hierarchy for ray and
//! closest-point queries, which side of a surface a point is on, implicit surfaces polygonized
//! into the skin, and the skin pushed out over what lies under it.
//!
//! Everything here is pure: no IO, f64, metres, in whatever frame the caller names.

pub mod bvh;
pub mod carve;
pub mod cover;
pub mod distance;
pub mod implicit;
pub mod mesh;
pub mod shapes;
pub mod side;
pub mod skinning;

pub use bvh::{Bvh, ClosestPoint, RayHit};
pub use mesh::{MeshTopology, TriMesh};

/// A heap entry ordered by its key alone (`f64::total_cmp`), for the Dijkstra-like passes
/// over a mesh's edges; wrap it in [`std::cmp::Reverse`] to pop the smallest first.
#[derive(Clone, Copy, Debug)]
pub struct Keyed<T>(pub f64, pub T);

impl<T> PartialEq for Keyed<T> {
    fn eq(&self, o: &Self) -> bool {
        self.0.total_cmp(&o.0).is_eq()
    }
}

impl<T> Eq for Keyed<T> {}

impl<T> PartialOrd for Keyed<T> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

impl<T> Ord for Keyed<T> {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

/// Hermite ramp: 0 at `e0`, 1 at `e1` (either order), smooth between.
pub fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::smoothstep;

    #[test]
    fn smoothstep_ramps_either_way_and_clamps() {
        assert_eq!(smoothstep(0.0, 2.0, -1.0), 0.0);
        assert_eq!(smoothstep(0.0, 2.0, 1.0), 0.5);
        assert_eq!(smoothstep(0.0, 2.0, 3.0), 1.0);
        assert_eq!(smoothstep(2.0, 0.0, 0.0), 1.0);
        assert!((smoothstep(2.0, 0.0, 0.5) - (1.0 - smoothstep(0.0, 2.0, 0.5))).abs() < 1e-12);
    }
}
