//! The creature spec: a human-editable, anatomical description of a canonical creature in
//! TOML files (canonical/horse/ for the horse). Geometry is written in world coordinates
//! of the standing rest pose (metres, +Y up, +Z toward the head, +X to the left), for the
//! left side and the midline; paired parts are mirrored to the right.
//!
//! [`Spec::load`] reads a spec directory (IO); [`Spec::parse`] is pure; [`Spec::resolve`]
//! expands chains, series and mirroring into a flat, checked list of parts.

mod error;
mod ranges;
mod resolve;

pub use error::{SpecError, SpecLocation};
pub use resolve::{
    BlobGeom, BoneGeom, MarkerDef, MuscleDef, Resolved, SegmentDef, TissueDef, TubeGeom,
};

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The spec files, in the order they are read.
pub const FILES: [&str; 7] = [
    "creature.toml",
    "skeleton.toml",
    "muscles.toml",
    "tissue.toml",
    "markers.toml",
    "zones.toml",
    "morph.toml",
];

/// A number, or a piecewise-linear curve of `[x, value]` keys (clamped at the ends), used
/// for values that vary along a chain (by element index) or a muscle (by fraction 0..1).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Curve {
    /// The same everywhere.
    Constant(f64),
    /// Keys `[x, value]`, in increasing x.
    Keys(Vec<[f64; 2]>),
}

impl Curve {
    /// The value at `x`.
    pub fn at(&self, x: f64) -> f64 {
        match self {
            Curve::Constant(v) => *v,
            Curve::Keys(k) => {
                if k.is_empty() {
                    return 0.0;
                }
                if x <= k[0][0] {
                    return k[0][1];
                }
                for w in k.windows(2) {
                    if x <= w[1][0] {
                        let f = (x - w[0][0]) / (w[1][0] - w[0][0]).max(1e-12);
                        return w[0][1] + (w[1][1] - w[0][1]) * f;
                    }
                }
                k[k.len() - 1][1]
            }
        }
    }
}

/// creature.toml: the creature and the skin-building parameters.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreatureSpec {
    /// Short name, e.g. `horse`.
    pub name: String,
    /// One line on what it is.
    pub description: String,
    /// How the skin is made from the components.
    pub skin: SkinParams,
    /// How feature vertices are found.
    pub features: FeatureParams,
}

/// Skin construction: smooth union of the components, polygonized and relaxed.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkinParams {
    /// Grid spacing of the polygonizer, metres (sets the vertex count).
    pub cell: f64,
    /// Blend radius of the smooth union, metres.
    pub blend: f64,
    /// Blend radius by zone (paired zones without prefix), where it differs from `blend`:
    /// small over the lower legs, whose bones and tendons show through the skin.
    #[serde(default)]
    pub zone_blend: std::collections::BTreeMap<String, f64>,
    /// Tangential relaxation passes after polygonizing.
    pub relax_passes: usize,
    /// Skin thickness over bone, metres.
    pub bone_inflate: f64,
    /// Skin thickness over muscle, metres.
    pub muscle_inflate: f64,
    /// Skin thickness over tissue, metres.
    pub tissue_inflate: f64,
}

/// Feature vertices (§2): rays from components along their normals to the skin.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureParams {
    /// A bone counts when the skin is at most this far along its normal, metres.
    pub bone_depth: f64,
    /// A muscle counts when the skin is at most this far along its normal, metres.
    pub muscle_depth: f64,
    /// A tissue ellipsoid counts when the skin is at most this far, metres (the paper
    /// anchors to bones and muscles only; tissue anchors cover the barrel and the tail,
    /// where no bone or muscle is near the skin).
    pub tissue_depth: f64,
    /// Rays hitting the skin at a larger angle than acos(min_cos) are grazing: dropped.
    pub min_cos: f64,
    /// Minimum distance between two feature vertices, metres.
    pub spacing: f64,
}

/// skeleton.toml: segments, chains of segments and series of segments.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SkeletonSpec {
    /// Chains (vertebrae): segments spaced along a path, each the child of the previous.
    #[serde(default)]
    pub chain: Vec<ChainSpec>,
    /// Series (ribs): one segment per index, each the child of an indexed parent.
    #[serde(default)]
    pub series: Vec<SeriesSpec>,
    /// Single segments.
    #[serde(default)]
    pub segment: Vec<SegmentSpec>,
}

/// One segment.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    /// Name; paired segments get `l_`/`r_` prefixes.
    pub name: String,
    /// Defined on the left and mirrored to the right.
    #[serde(default)]
    pub paired: bool,
    /// Parent segment (the same side is used for a paired parent); none for the root.
    pub parent: Option<String>,
    /// Joint centre, rest pose, world.
    pub joint: [f64; 3],
    /// Far end; defaults to the first child's joint.
    pub tip: Option<[f64; 3]>,
    /// Joint (flexion) axis, world; default +X (lateral).
    pub axis: Option<[f64; 3]>,
    /// Geodesic zone of its skin.
    pub zone: String,
    /// Its bone, if it has one.
    pub bone: Option<BoneSpec>,
}

/// A chain of segments (e.g. the thoracic vertebrae): element `first` is the child of
/// `parent`, each next element the child of the previous; joints are evenly spaced along
/// `path` (world polyline from the first element's joint to the last element's far end).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    /// Name pattern with `{}` for the index, e.g. `t{}`.
    pub name: String,
    /// Index of the element attached to the parent.
    pub first: i64,
    /// Index of the far element.
    pub last: i64,
    /// Parent of the first element.
    pub parent: Option<String>,
    /// World polyline.
    pub path: Vec<[f64; 3]>,
    /// Zone of every element, unless `zones` is given.
    pub zone: Option<String>,
    /// Zones by inclusive index range `[from, to, zone]`.
    #[serde(default)]
    pub zones: Vec<(i64, i64, String)>,
    /// Vertebra shape, varying by index.
    pub vertebra: Option<VertebraSpec>,
    /// Whether the skin wraps these bones (false where tissue and muscle make the contour).
    #[serde(default = "yes")]
    pub skin: bool,
}

/// Vertebra template: body, spinous process, transverse processes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VertebraSpec {
    /// Body radius, metres.
    pub body: Curve,
    /// Height of the spinous process tip above the body's axis, metres (world up).
    pub spine: Curve,
    /// Lean of the spinous process toward the tail, degrees (negative: toward the head).
    #[serde(default = "zero_curve")]
    pub spine_tilt: Curve,
    /// Half-span of the transverse processes, metres.
    #[serde(default = "zero_curve")]
    pub transverse: Curve,
}

fn zero_curve() -> Curve {
    Curve::Constant(0.0)
}

/// A series of paired segments, one per index (the ribs).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeriesSpec {
    /// Name pattern with `{}`, e.g. `rib{}`.
    pub name: String,
    /// First index.
    pub first: i64,
    /// Last index.
    pub last: i64,
    /// Parent pattern with `{}`, e.g. `t{}`.
    pub parent: String,
    /// Zones by inclusive index range `[from, to, zone]`.
    pub zones: Vec<(i64, i64, String)>,
    /// Rib shape, varying by index.
    pub rib: RibSpec,
}

/// Rib template: an arch from the vertebra out to the barrel's width and down to its
/// ventral end.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RibSpec {
    /// Lateral half-width of the rib cage at this rib, metres.
    pub half_width: Curve,
    /// Height of the ventral end, metres.
    pub ventral_y: Curve,
    /// Lateral offset of the ventral end, metres.
    pub ventral_x: Curve,
    /// How far back the ventral end lies behind the head of the rib, metres.
    pub slant: Curve,
    /// Half-width of the rib's flat section, metres.
    pub radius: Curve,
}

/// A bone's shape: an optional long-bone template along the segment plus any tubes and
/// blobs, all in world coordinates of the rest pose.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct BoneSpec {
    /// Long bone along the segment's axis.
    pub long: Option<LongSpec>,
    /// Swept tubes.
    #[serde(default)]
    pub tube: Vec<TubeSpec>,
    /// Ellipsoids.
    #[serde(default)]
    pub blob: Vec<BlobSpec>,
    /// Whether the skin wraps this bone (false for bones deep inside tissue).
    #[serde(default = "yes")]
    pub skin: bool,
    /// Skin thickness over this bone, metres, when it differs from the creature's
    /// `skin.bone_inflate` (thin over the cannons).
    pub inflate: Option<f64>,
}

fn yes() -> bool {
    true
}

/// Long bone: epiphyses of radius `ends` at the joint and the tip, a shaft between.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LongSpec {
    /// Radii at the joint end and the tip end, metres.
    pub ends: [f64; 2],
    /// Shaft radius, metres.
    pub shaft: f64,
    /// Ratio of the cranio-caudal to the lateral radius.
    #[serde(default = "one")]
    pub flat: f64,
    /// Gaps left at the joint and the tip, fractions of the length.
    #[serde(default = "small_inset")]
    pub inset: [f64; 2],
}

fn one() -> f64 {
    1.0
}

fn small_inset() -> [f64; 2] {
    [0.03, 0.03]
}

/// A tube through `points` = `[x, y, z, ru, rv]`: centre and half-extents along the side
/// axis (`side`, projected perpendicular to the tube) and across it.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TubeSpec {
    /// Section centres and half-extents.
    pub points: Vec<[f64; 5]>,
    /// Side direction, world; default +X.
    #[serde(default = "plus_x")]
    pub side: [f64; 3],
    /// Also add the tube mirrored across the median plane (for a midline bone).
    #[serde(default)]
    pub mirror: bool,
}

fn plus_x() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}

/// An ellipsoid: centre, radii, and rotation (degrees about X, then Y, then Z).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlobSpec {
    /// Centre, world.
    pub center: [f64; 3],
    /// Radii along its own axes.
    pub radii: [f64; 3],
    /// Rotation, degrees, applied X then Y then Z.
    #[serde(default)]
    pub rotate: [f64; 3],
    /// Also add the blob mirrored across the median plane.
    #[serde(default)]
    pub mirror: bool,
}

/// muscles.toml.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MusclesSpec {
    /// Muscles, written for the left side and mirrored.
    #[serde(default)]
    pub muscle: Vec<MuscleSpec>,
}

/// A point on a segment, world rest coordinates.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointOn {
    /// The segment (side resolved like a parent).
    pub segment: String,
    /// The point, world, rest pose.
    pub at: [f64; 3],
    /// For anchors: the slice index this point holds.
    pub slice: Option<usize>,
}

/// A muscle (§2): a generalized cylinder of octagonal slices.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleSpec {
    /// Name (`l_`/`r_` are added).
    pub name: String,
    /// Origin (slice 0), on a bone.
    pub origin: PointOn,
    /// Insertion (last slice), on a bone.
    pub insertion: PointOn,
    /// Anchors of intermediate slices, each with its `slice`.
    #[serde(default)]
    pub via: Vec<PointOn>,
    /// Number of slices, at least 3.
    pub slices: usize,
    /// Half-thickness along the muscle, by fraction 0 (origin) to 1 (insertion), metres.
    pub thickness: Curve,
    /// Half-width along the muscle, metres.
    pub width: Curve,
    /// Outward direction at the origin (thickness axis), world; default +X.
    #[serde(default = "plus_x")]
    pub outward: [f64; 3],
    /// Outward direction at the insertion; default the same as `outward`.
    pub outward_insertion: Option<[f64; 3]>,
}

/// tissue.toml.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TissueSpec {
    /// Tissue ellipsoids.
    #[serde(default)]
    pub tissue: Vec<TissueItem>,
}

/// One tissue ellipsoid.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TissueItem {
    /// Name (`l_`/`r_` added when paired).
    pub name: String,
    /// Carrying segment.
    pub segment: String,
    /// Defined on the left and mirrored.
    #[serde(default)]
    pub paired: bool,
    /// Centre, world.
    pub center: [f64; 3],
    /// Radii.
    pub radii: [f64; 3],
    /// Rotation, degrees, X then Y then Z.
    #[serde(default)]
    pub rotate: [f64; 3],
}

/// markers.toml.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MarkersSpec {
    /// Landmarks: `l_` markers also place their `r_` mirror unless it is given.
    #[serde(default)]
    pub marker: Vec<MarkerItem>,
}

/// One landmark: a point at or under the skin; the marker vertex is the skin vertex
/// nearest to it.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerItem {
    /// Protocol id.
    pub id: String,
    /// Landmark position, world.
    pub at: [f64; 3],
    /// The segment whose bone carries the landmark (an `l_` marker names the left one; its
    /// mirror takes the right): for a landmark nearer another component at rest than its
    /// own bone, as the point of the elbow is to the ribs. By default, the nearest bone
    /// or muscle.
    #[serde(default)]
    pub on: Option<String>,
}

/// zones.toml.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ZonesSpec {
    /// Zones in order.
    #[serde(default)]
    pub zone: Vec<ZoneItem>,
}

/// A geodesic zone.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoneItem {
    /// Name (`l_`/`r_` added when paired).
    pub name: String,
    /// One per side.
    #[serde(default)]
    pub paired: bool,
}

/// A whole spec, parsed, with its sources kept for error locations.
#[derive(Clone, Debug)]
pub struct Spec {
    /// The directory it was read from.
    pub dir: PathBuf,
    /// creature.toml.
    pub creature: CreatureSpec,
    /// skeleton.toml.
    pub skeleton: SkeletonSpec,
    /// muscles.toml.
    pub muscles: MusclesSpec,
    /// tissue.toml.
    pub tissue: TissueSpec,
    /// markers.toml.
    pub markers: MarkersSpec,
    /// zones.toml.
    pub zones: ZonesSpec,
    /// morph.toml.
    pub morph: crate::morph::MorphRules,
    sources: Vec<(String, String)>,
}

impl Spec {
    /// Reads and parses the spec files in `dir`.
    pub fn load(dir: &Path) -> Result<Spec, SpecError> {
        let mut sources = Vec::new();
        for f in FILES {
            let file = dir.join(f);
            let text = crate::bounded::read_text(&file, crate::bounded::SPEC_FILE)
                .map_err(|source| SpecError::Read { file, source })?;
            sources.push((f.to_string(), text));
        }
        Spec::parse(dir, sources)
    }

    /// Parses spec sources given as (file name, text) for each of [`FILES`].
    pub fn parse(dir: &Path, sources: Vec<(String, String)>) -> Result<Spec, SpecError> {
        let text = |name: &str| {
            sources
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, t)| t.as_str())
                .unwrap_or("")
        };
        for f in FILES {
            ranges::check(dir, f, text(f))?;
        }
        Ok(Spec {
            dir: dir.to_path_buf(),
            creature: de(dir, FILES[0], text(FILES[0]))?,
            skeleton: de(dir, FILES[1], text(FILES[1]))?,
            muscles: de(dir, FILES[2], text(FILES[2]))?,
            tissue: de(dir, FILES[3], text(FILES[3]))?,
            markers: de(dir, FILES[4], text(FILES[4]))?,
            zones: de(dir, FILES[5], text(FILES[5]))?,
            morph: de(dir, FILES[6], text(FILES[6]))?,
            sources,
        })
    }

    /// Where `field = "value"` (or failing that, `"value"`) first occurs in `file`.
    pub fn locate(&self, file: &str, field: &str, value: &str) -> SpecLocation {
        let text = self
            .sources
            .iter()
            .find(|(n, _)| n == file)
            .map(|(_, t)| t.as_str());
        let line = text.map(|t| find_line(t, field, value)).unwrap_or(0);
        SpecLocation {
            file: self.dir.join(file),
            line,
            field: field.to_string(),
        }
    }

    /// The text of one spec file (empty when it was not given).
    pub fn source(&self, file: &str) -> &str {
        self.sources
            .iter()
            .find(|(n, _)| n == file)
            .map(|(_, t)| t.as_str())
            .unwrap_or("")
    }

    /// Every line where `field = "value"` occurs in `file` (for duplicate reports).
    pub fn lines_of(&self, file: &str, field: &str, value: &str) -> Vec<usize> {
        let Some(text) = self.sources.iter().find(|(n, _)| n == file).map(|(_, t)| t) else {
            return Vec::new();
        };
        text.lines()
            .enumerate()
            .filter(|(_, l)| assigns(l, field, value))
            .map(|(i, _)| i + 1)
            .collect()
    }
}

fn assigns(line: &str, field: &str, value: &str) -> bool {
    let quoted = format!("\"{value}\"");
    let mut rest = line;
    while let Some(i) = rest.find(field) {
        let before_ok = i == 0
            || !rest.as_bytes()[i - 1].is_ascii_alphanumeric() && rest.as_bytes()[i - 1] != b'_';
        let after = rest[i + field.len()..].trim_start();
        if before_ok
            && after
                .strip_prefix('=')
                .is_some_and(|v| v.trim_start().starts_with(&quoted))
        {
            return true;
        }
        rest = &rest[i + field.len()..];
    }
    false
}

fn find_line(text: &str, field: &str, value: &str) -> usize {
    let quoted = format!("\"{value}\"");
    text.lines()
        .position(|l| assigns(l, field, value))
        .or_else(|| text.lines().position(|l| l.contains(&quoted)))
        .map(|i| i + 1)
        .unwrap_or(0)
}

fn de<T: for<'de> Deserialize<'de>>(dir: &Path, file: &str, text: &str) -> Result<T, SpecError> {
    toml::from_str(text).map_err(|e| {
        let (line, field) = match e.span() {
            Some(span) => {
                let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
                let l = text.lines().nth(line - 1).unwrap_or("");
                let key = l
                    .split('=')
                    .next()
                    .unwrap_or("")
                    .trim()
                    .trim_matches(['[', ']']);
                (line, key.to_string())
            }
            None => (0, String::new()),
        };
        let message = e.message().to_string();
        SpecError::Syntax {
            at: SpecLocation {
                file: dir.join(file),
                line,
                field,
            },
            message,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_interpolate_and_clamp() {
        let c = Curve::Keys(vec![[0.0, 1.0], [10.0, 3.0]]);
        assert_eq!(c.at(-5.0), 1.0);
        assert_eq!(c.at(5.0), 2.0);
        assert_eq!(c.at(50.0), 3.0);
        assert_eq!(Curve::Constant(4.0).at(7.0), 4.0);
    }

    #[test]
    fn a_malformed_number_names_file_line_and_field() {
        let text = "name = \"x\"\ndescription = \"y\"\n[skin]\ncell = 0.01.5\n";
        let err = de::<CreatureSpec>(Path::new("spec"), "creature.toml", text).expect_err("bad");
        let msg = err.to_string();
        assert!(msg.contains("creature.toml:4"), "{msg}");
        assert!(msg.contains("cell"), "{msg}");
    }

    #[test]
    fn locate_finds_assignments_not_substrings() {
        let text = "name = \"t1\"\nparent = \"t12\"\nparent = \"t1\"\n";
        assert_eq!(find_line(text, "parent", "t1"), 3);
        assert_eq!(find_line(text, "name", "t1"), 1);
        assert!(!assigns("xparent = \"t1\"", "parent", "t1"));
    }
}
