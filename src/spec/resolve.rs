//! Expands a parsed spec into a flat, checked list of parts: chains and series become
//! segments, paired parts are mirrored to the right, names are resolved and every
//! reference is checked, with the file and line of any problem.

use super::*;
use crate::geometry::shapes::Section;
use crate::model::Side;
use crate::protocol;
use glam::{DMat3, DVec3};
use std::collections::HashMap;

/// A tube of a bone, world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct TubeGeom {
    /// Sections.
    pub sections: Vec<Section>,
    /// Side axis hint.
    pub side: DVec3,
}

/// An ellipsoid of a bone, world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct BlobGeom {
    /// Centre.
    pub center: DVec3,
    /// Axes (columns), a rotation.
    pub axes: DMat3,
    /// Radii.
    pub radii: DVec3,
}

/// A bone's geometry in world coordinates, rest pose.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct BoneGeom {
    /// Tubes.
    pub tubes: Vec<TubeGeom>,
    /// Ellipsoids.
    pub blobs: Vec<BlobGeom>,
    /// Whether the skin wraps it.
    pub skin: bool,
    /// Skin thickness over it, when not the creature's default.
    pub inflate: Option<f64>,
}

/// A resolved segment.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentDef {
    /// Full name.
    pub name: String,
    /// Side.
    pub side: Side,
    /// Index of the parent in [`Resolved::segments`].
    pub parent: Option<usize>,
    /// Joint, world.
    pub joint: DVec3,
    /// Far end, world.
    pub tip: DVec3,
    /// Flexion axis, world.
    pub axis: DVec3,
    /// Index into [`Resolved::zones`].
    pub zone: usize,
    /// The bone, if any.
    pub bone: Option<BoneGeom>,
}

/// A resolved muscle: attachment points in world coordinates with their segments.
#[derive(Clone, Debug, PartialEq)]
pub struct MuscleDef {
    /// Full name.
    pub name: String,
    /// (segment, world point, slice) from origin to insertion.
    pub points: Vec<(usize, DVec3, usize)>,
    /// Half-thickness and half-width of each slice.
    pub radii: Vec<(f64, f64)>,
    /// Outward direction at the origin and at the insertion, world.
    pub outward: (DVec3, DVec3),
}

/// A resolved tissue ellipsoid, world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct TissueDef {
    /// Full name.
    pub name: String,
    /// Carrying segment.
    pub segment: usize,
    /// The ellipsoid.
    pub blob: BlobGeom,
}

/// A resolved marker landmark, in protocol order.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerDef {
    /// Protocol id.
    pub id: String,
    /// Landmark, world.
    pub at: DVec3,
    /// The segment whose bone carries it, when the spec names one (markers.toml `on`).
    pub on: Option<usize>,
}

/// The flat, checked creature description.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    /// Segments, parents before children.
    pub segments: Vec<SegmentDef>,
    /// Muscles.
    pub muscles: Vec<MuscleDef>,
    /// Tissue.
    pub tissues: Vec<TissueDef>,
    /// Markers in protocol order.
    pub markers: Vec<MarkerDef>,
    /// Zone names.
    pub zones: Vec<String>,
    /// The morph rules, checked against the parts above.
    pub morph: crate::morph::MorphRules,
}

const MIRROR: DVec3 = DVec3::new(-1.0, 1.0, 1.0);

fn v3(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

/// Rotation from degrees about X, then Y, then Z.
pub fn rotation_deg(r: [f64; 3]) -> DMat3 {
    DMat3::from_euler(
        glam::EulerRot::ZYX,
        r[2].to_radians(),
        r[1].to_radians(),
        r[0].to_radians(),
    )
}

impl BlobGeom {
    fn mirrored(&self) -> BlobGeom {
        let m = DMat3::from_diagonal(MIRROR);
        let mut axes = m * self.axes;
        axes.x_axis = -axes.x_axis;
        BlobGeom {
            center: self.center * MIRROR,
            axes,
            radii: self.radii,
        }
    }
}

impl TubeGeom {
    fn mirrored(&self) -> TubeGeom {
        TubeGeom {
            sections: self
                .sections
                .iter()
                .map(|s| Section {
                    center: s.center * MIRROR,
                    ..*s
                })
                .collect(),
            side: self.side * MIRROR,
        }
    }
}

impl BoneGeom {
    fn mirrored(&self) -> BoneGeom {
        BoneGeom {
            tubes: self.tubes.iter().map(TubeGeom::mirrored).collect(),
            blobs: self.blobs.iter().map(BlobGeom::mirrored).collect(),
            skin: self.skin,
            inflate: self.inflate,
        }
    }
}

fn closest_name<'a>(
    name: &str,
    names: impl Iterator<Item = &'a String>,
    bare_names: bool,
) -> String {
    // Compare without side prefixes (the spec writes paired names bare), and prefer the
    // longest shared prefix; a substring match counts extra.
    let bare = |n: &'a str| {
        n.strip_prefix("l_")
            .or_else(|| n.strip_prefix("r_"))
            .unwrap_or(n)
    };
    let want = name
        .strip_prefix("l_")
        .or_else(|| name.strip_prefix("r_"))
        .unwrap_or(name);
    let mut best: Option<(usize, &str)> = None;
    for n in names {
        let b = bare(n.as_str());
        let common = b
            .chars()
            .zip(want.chars())
            .take_while(|(a, b)| a == b)
            .count();
        let score = common
            + if b.contains(want) || want.contains(b) {
                3
            } else {
                0
            };
        if best.is_none_or(|(s, _)| score > s) {
            best = Some((score, if bare_names { b } else { n.as_str() }));
        }
    }
    match best {
        Some((s, n)) if s >= 3 => format!(" (did you mean `{n}`?)"),
        _ => String::new(),
    }
}

#[derive(Clone)]
struct Pending {
    name: String,
    side: Side,
    parent: Option<(String, &'static str, String)>, // (full parent name, file, raw value)
    joint: DVec3,
    tip: Option<DVec3>,
    axis: DVec3,
    zone: String,
    bone: Option<BoneGeom>,
    long: Option<LongSpec>,
    vertebra: Option<(VertebraSpec, f64, bool)>,
    file: &'static str,
    raw_name: String,
}

fn zone_name(zones: &HashMap<String, bool>, zone: &str, side: Side) -> String {
    match (zones.get(zone), side) {
        (Some(true), Side::Left) => format!("l_{zone}"),
        (Some(true), Side::Right) => format!("r_{zone}"),
        _ => zone.to_string(),
    }
}

fn bone_geom(b: &BoneSpec) -> BoneGeom {
    let mut g = BoneGeom {
        skin: b.skin,
        inflate: b.inflate,
        ..Default::default()
    };
    for t in &b.tube {
        let tube = TubeGeom {
            sections: t
                .points
                .iter()
                .map(|p| Section {
                    center: DVec3::new(p[0], p[1], p[2]),
                    ru: p[3],
                    rv: p[4],
                })
                .collect(),
            side: v3(t.side),
        };
        if t.mirror {
            g.tubes.push(tube.mirrored());
        }
        g.tubes.push(tube);
    }
    for b in &b.blob {
        let blob = BlobGeom {
            center: v3(b.center),
            axes: rotation_deg(b.rotate),
            radii: v3(b.radii),
        };
        if b.mirror {
            g.blobs.push(blob.mirrored());
        }
        g.blobs.push(blob);
    }
    g
}

/// The sections of a long bone from `joint` to `tip`.
fn long_bone(l: &LongSpec, joint: DVec3, tip: DVec3, axis: DVec3) -> TubeGeom {
    let d = tip - joint;
    let a = joint + d * l.inset[0];
    let b = tip - d * l.inset[1];
    let fr: [f64; 11] = [0.0, 0.04, 0.1, 0.18, 0.3, 0.5, 0.7, 0.82, 0.9, 0.96, 1.0];
    let sections = fr
        .iter()
        .map(|&f| {
            let bump0 = (1.0 - f / 0.28).max(0.0).powi(2);
            let bump1 = (1.0 - (1.0 - f) / 0.28).max(0.0).powi(2);
            let mut r = l.shaft + (l.ends[0] - l.shaft) * bump0 + (l.ends[1] - l.shaft) * bump1;
            // Round the ends off.
            if f == 0.0 || f == 1.0 {
                r *= 0.55;
            } else if !(0.05..=0.95).contains(&f) {
                r *= 0.88;
            }
            Section {
                center: a.lerp(b, f),
                ru: r,
                rv: r * l.flat,
            }
        })
        .collect();
    TubeGeom {
        sections,
        side: axis,
    }
}

/// A vertebra between `joint` and `tip`: body, spinous process, transverse processes.
fn vertebra(v: &VertebraSpec, i: f64, joint: DVec3, tip: DVec3) -> BoneGeom {
    let body = v.body.at(i);
    let spine = v.spine.at(i);
    let tilt = v.spine_tilt.at(i).to_radians();
    let trans = v.transverse.at(i);
    let d = tip - joint;
    let len = d.length().max(1e-6);
    let t = d / len;
    let mut g = BoneGeom {
        skin: true,
        ..Default::default()
    };
    let c = joint.lerp(tip, 0.5);
    let sec = |f: f64, r: f64| Section {
        center: joint + d * f,
        ru: r,
        rv: r,
    };
    g.tubes.push(TubeGeom {
        sections: vec![
            sec(0.06, body * 0.7),
            sec(0.14, body),
            sec(0.86, body),
            sec(0.94, body * 0.7),
        ],
        side: DVec3::X,
    });
    if spine > body {
        // Dorsal direction: world up, made perpendicular to the column; leaning back by
        // `tilt` (toward the tail is -Z in the world frame).
        let up = (DVec3::Y - t * DVec3::Y.dot(t)).normalize_or(DVec3::Y);
        let back = DVec3::NEG_Z;
        let dir = (up * tilt.cos() + (back - up * back.dot(up)).normalize_or_zero() * tilt.sin())
            .normalize_or(up);
        let w = (len * 0.32).min(0.05);
        g.tubes.push(TubeGeom {
            sections: vec![
                Section {
                    center: c + dir * (body * 0.5),
                    ru: 0.008,
                    rv: w,
                },
                Section {
                    center: c + dir * (spine * 0.6),
                    ru: 0.007,
                    rv: w * 0.9,
                },
                Section {
                    center: c + dir * (spine - 0.012),
                    ru: 0.009,
                    rv: w * 0.8,
                },
                Section {
                    center: c + dir * spine,
                    ru: 0.004,
                    rv: w * 0.4,
                },
            ],
            side: DVec3::X,
        });
    }
    if trans > body {
        for s in [1.0, -1.0] {
            let lat = DVec3::new(s, 0.0, 0.0);
            g.tubes.push(TubeGeom {
                sections: vec![
                    Section {
                        center: c + lat * (body * 0.5),
                        ru: 0.007,
                        rv: (len * 0.3).min(0.03),
                    },
                    Section {
                        center: c + lat * trans,
                        ru: 0.005,
                        rv: (len * 0.25).min(0.025),
                    },
                ],
                side: DVec3::Y,
            });
        }
    }
    g
}

/// A rib from `head` arching out to `half_width` and down to `end`.
fn rib(half_width: f64, radius: f64, head: DVec3, end: DVec3) -> TubeGeom {
    let dy = head.y - end.y;
    let dz = end.z - head.z;
    let p = |fx: f64, fy: f64, fz: f64| DVec3::new(fx, head.y - dy * fy, head.z + dz * fz);
    let pts = [
        head,
        p(half_width * 0.62, 0.06, 0.12),
        p(half_width * 0.92, 0.25, 0.35),
        p(half_width, 0.48, 0.55),
        p(half_width * 0.92, 0.72, 0.75),
        p((half_width * 0.7).max(end.x), 0.9, 0.92),
        end,
    ];
    TubeGeom {
        sections: pts
            .iter()
            .map(|c| Section {
                center: *c,
                ru: radius * 0.45,
                rv: radius,
            })
            .collect(),
        side: DVec3::X,
    }
}

fn indices(first: i64, last: i64) -> Vec<i64> {
    if first <= last {
        (first..=last).collect()
    } else {
        (last..=first).rev().collect()
    }
}

fn point_along(path: &[DVec3], f: f64) -> DVec3 {
    let total: f64 = path.windows(2).map(|w| w[0].distance(w[1])).sum();
    let mut target = f.clamp(0.0, 1.0) * total;
    for w in path.windows(2) {
        let l = w[0].distance(w[1]);
        if target <= l || l == 0.0 {
            return w[0].lerp(w[1], if l > 0.0 { target / l } else { 0.0 });
        }
        target -= l;
    }
    *path.last().unwrap_or(&DVec3::ZERO)
}

impl Spec {
    /// Expands and checks the spec. Errors name the file, line and field.
    pub fn resolve(&self) -> Result<Resolved, SpecError> {
        const SK: &str = "skeleton.toml";
        // Zones.
        let mut zone_kind: HashMap<String, bool> = HashMap::new();
        let mut zones = Vec::new();
        for z in &self.zones.zone {
            if zone_kind.insert(z.name.clone(), z.paired).is_some() {
                return Err(self.duplicate("zones.toml", "name", &z.name));
            }
            if z.paired {
                zones.push(format!("l_{}", z.name));
                zones.push(format!("r_{}", z.name));
            } else {
                zones.push(z.name.clone());
            }
        }
        let zone_index: HashMap<&str, usize> = zones
            .iter()
            .enumerate()
            .map(|(i, z)| (z.as_str(), i))
            .collect();

        // Gather pending segments (left/midline), then mirror.
        let mut pending: Vec<Pending> = Vec::new();
        for c in &self.skeleton.chain {
            let idx = indices(c.first, c.last);
            let path: Vec<DVec3> = c.path.iter().map(|p| v3(*p)).collect();
            if path.len() < 2 {
                return Err(SpecError::Invalid {
                    at: self.locate(SK, "name", &c.name),
                    message: format!("chain `{}` needs a path of at least two points", c.name),
                });
            }
            let n = idx.len() as f64;
            for (k, &i) in idx.iter().enumerate() {
                let name = c.name.replace("{}", &i.to_string());
                let zone = match (&c.zone, c.zones.iter().find(|z| in_range(i, z.0, z.1))) {
                    (_, Some(z)) => z.2.clone(),
                    (Some(z), None) => z.clone(),
                    (None, None) => {
                        return Err(SpecError::Invalid {
                            at: self.locate(SK, "name", &c.name),
                            message: format!("no zone covers element {i} of chain `{}`", c.name),
                        });
                    }
                };
                let parent = if k == 0 {
                    c.parent.clone()
                } else {
                    Some(c.name.replace("{}", &idx[k - 1].to_string()))
                };
                pending.push(Pending {
                    raw_name: c.name.clone(),
                    name,
                    side: Side::Midline,
                    parent: parent
                        .map(|p| (p.clone(), SK, if k == 0 { p } else { c.name.clone() })),
                    joint: point_along(&path, k as f64 / n),
                    tip: Some(point_along(&path, (k + 1) as f64 / n)),
                    axis: DVec3::X,
                    zone,
                    bone: None,
                    long: None,
                    vertebra: c.vertebra.clone().map(|v| (v, i as f64, c.skin)),
                    file: SK,
                });
            }
        }
        for s in &self.skeleton.segment {
            pending.push(Pending {
                raw_name: s.name.clone(),
                name: s.name.clone(),
                side: if s.paired { Side::Left } else { Side::Midline },
                parent: s.parent.clone().map(|p| (p.clone(), SK, p)),
                joint: v3(s.joint),
                tip: s.tip.map(v3),
                axis: s.axis.map(v3).unwrap_or(DVec3::X),
                zone: s.zone.clone(),
                bone: s.bone.as_ref().map(bone_geom),
                long: s.bone.as_ref().and_then(|b| b.long.clone()),
                vertebra: None,
                file: SK,
            });
        }
        // Series (ribs) need their parents' joints: resolve after the others are known.
        let joint_of: HashMap<String, DVec3> =
            pending.iter().map(|p| (p.name.clone(), p.joint)).collect();
        for sr in &self.skeleton.series {
            for i in indices(sr.first, sr.last) {
                let parent = sr.parent.replace("{}", &i.to_string());
                let Some(pj) = joint_of.get(&parent) else {
                    return Err(self.unknown(
                        SK,
                        "parent",
                        &sr.parent,
                        &parent,
                        "segment",
                        joint_of.keys(),
                    ));
                };
                let Some(zone) = sr.zones.iter().find(|z| in_range(i, z.0, z.1)) else {
                    return Err(SpecError::Invalid {
                        at: self.locate(SK, "name", &sr.name),
                        message: format!("no zone covers element {i} of series `{}`", sr.name),
                    });
                };
                let x = i as f64;
                let head = *pj + DVec3::new(0.035, 0.0, 0.0);
                let end = DVec3::new(
                    sr.rib.ventral_x.at(x),
                    sr.rib.ventral_y.at(x),
                    head.z - sr.rib.slant.at(x),
                );
                let tube = rib(sr.rib.half_width.at(x), sr.rib.radius.at(x), head, end);
                pending.push(Pending {
                    raw_name: sr.name.clone(),
                    name: sr.name.replace("{}", &i.to_string()),
                    side: Side::Left,
                    parent: Some((parent, SK, sr.parent.clone())),
                    joint: head,
                    tip: Some(end),
                    axis: DVec3::X,
                    zone: zone.2.clone(),
                    bone: Some(BoneGeom {
                        tubes: vec![tube],
                        blobs: vec![],
                        skin: false,
                        inflate: None,
                    }),
                    long: None,
                    vertebra: None,
                    file: SK,
                });
            }
        }
        // Names: unique among the written (left/midline) names.
        let mut seen: HashMap<String, usize> = HashMap::new();
        for (i, p) in pending.iter().enumerate() {
            if seen.insert(p.name.clone(), i).is_some() {
                return Err(self.duplicate(p.file, "name", &p.raw_name));
            }
        }
        let paired: HashMap<String, bool> = pending
            .iter()
            .map(|p| (p.name.clone(), p.side == Side::Left))
            .collect();
        let full = |name: &str, side: Side| -> String {
            match (paired.get(name), side) {
                (Some(true), Side::Right) => format!("r_{name}"),
                (Some(true), _) => format!("l_{name}"),
                _ => name.to_string(),
            }
        };
        // Tips default to the first child's joint.
        let mut first_child: HashMap<String, DVec3> = HashMap::new();
        for p in &pending {
            if let Some((parent, _, _)) = &p.parent {
                first_child.entry(parent.clone()).or_insert(p.joint);
            }
        }
        // Expand sides and order parents before children.
        let mut expanded: Vec<(Pending, Side)> = Vec::new();
        for p in pending {
            if p.side == Side::Left {
                expanded.push((p.clone(), Side::Right));
                expanded.push((p, Side::Left));
            } else {
                expanded.push((p, Side::Midline));
            }
        }
        let mut segs: Vec<SegmentDef> = Vec::new();
        let mut index: HashMap<String, usize> = HashMap::new();
        let mut remaining: Vec<(Pending, Side)> = expanded;
        while !remaining.is_empty() {
            let before = remaining.len();
            let mut next = Vec::new();
            for (p, side) in remaining {
                let parent_full = p.parent.as_ref().map(|(n, _, _)| full(n, side));
                let parent_idx = match &parent_full {
                    None => None,
                    Some(n) => match index.get(n) {
                        Some(i) => Some(*i),
                        None => {
                            next.push((p, side));
                            continue;
                        }
                    },
                };
                let src_name = p.name.clone();
                let mirror = side == Side::Right;
                let mv = |v: DVec3| if mirror { v * MIRROR } else { v };
                let joint = mv(p.joint);
                let tip = match p.tip.or_else(|| first_child.get(&src_name).copied()) {
                    Some(t) => mv(t),
                    None => joint + DVec3::new(0.0, -0.05, 0.0),
                };
                if joint.distance(tip) < 1e-4 {
                    return Err(SpecError::Invalid {
                        at: self.locate(p.file, "name", &p.raw_name),
                        message: format!("segment `{}` has zero length (joint = tip)", p.name),
                    });
                }
                let axis = p.axis;
                let zname = zone_name(&zone_kind, &p.zone, side);
                let Some(&zone) = zone_index.get(zname.as_str()) else {
                    return Err(self.unknown(
                        p.file,
                        "zone",
                        &p.zone,
                        &p.zone,
                        "zone",
                        zones.iter(),
                    ));
                };
                let mut bone = p.bone.clone();
                if let Some(l) = &p.long {
                    bone.get_or_insert_with(|| BoneGeom {
                        skin: true,
                        ..Default::default()
                    })
                    .tubes
                    .insert(
                        0,
                        long_bone(
                            l,
                            p.joint,
                            p.tip
                                .or_else(|| first_child.get(&src_name).copied())
                                .unwrap_or(p.joint),
                            axis,
                        ),
                    );
                }
                if let Some((v, i, skin)) = &p.vertebra {
                    let mut vb = vertebra(v, *i, p.joint, p.tip.unwrap_or(p.joint));
                    vb.skin = *skin;
                    bone = Some(vb);
                }
                let bone = bone.map(|b| if mirror { b.mirrored() } else { b });
                let name = full(&src_name, side);
                index.insert(name.clone(), segs.len());
                segs.push(SegmentDef {
                    name,
                    side,
                    parent: parent_idx,
                    joint,
                    tip,
                    axis,
                    zone,
                    bone,
                });
            }
            if next.len() == before {
                // Nothing could be placed: a parent is missing (or there is a cycle).
                let (p, _) = &next[0];
                let (parent, file, raw) = p.parent.clone().unwrap_or_default();
                let names: Vec<String> = index.keys().cloned().collect();
                return Err(self.unknown(file, "parent", &raw, &parent, "segment", names.iter()));
            }
            remaining = next;
        }
        let roots = segs.iter().filter(|s| s.parent.is_none()).count();
        if roots != 1 {
            return Err(SpecError::Invalid {
                at: SpecLocation {
                    file: self.dir.join(SK),
                    line: 0,
                    field: "parent".into(),
                },
                message: format!(
                    "the hierarchy needs exactly one root (a segment without parent), found {roots}"
                ),
            });
        }

        let seg_of = |name: &str, side: Side| index.get(&full(name, side)).copied();
        // Muscles.
        const MU: &str = "muscles.toml";
        let mut muscles = Vec::new();
        let mut mnames: HashMap<String, ()> = HashMap::new();
        for m in &self.muscles.muscle {
            if mnames.insert(m.name.clone(), ()).is_some() {
                return Err(self.duplicate(MU, "name", &m.name));
            }
            if m.slices < 3 {
                return Err(SpecError::Invalid {
                    at: self.locate(MU, "name", &m.name),
                    message: format!(
                        "muscle `{}` needs at least 3 slices, has {}",
                        m.name, m.slices
                    ),
                });
            }
            let mut pts = vec![(&m.origin, 0usize)];
            for v in &m.via {
                let Some(s) = v.slice else {
                    return Err(SpecError::Invalid {
                        at: self.locate(MU, "segment", &v.segment),
                        message: format!("anchor of muscle `{}` needs `slice`", m.name),
                    });
                };
                pts.push((v, s));
            }
            pts.push((&m.insertion, m.slices - 1));
            if pts.windows(2).any(|w| w[1].1 <= w[0].1) {
                return Err(SpecError::Invalid {
                    at: self.locate(MU, "name", &m.name),
                    message: format!(
                        "muscle `{}`: anchor slices must increase strictly between 0 and {}",
                        m.name,
                        m.slices - 1
                    ),
                });
            }
            for side in [Side::Left, Side::Right] {
                let mut points = Vec::new();
                for (p, slice) in &pts {
                    let Some(seg) = seg_of(&p.segment, side) else {
                        return Err(self.unknown(
                            MU,
                            "segment",
                            &p.segment,
                            &p.segment,
                            "bone",
                            index.keys(),
                        ));
                    };
                    if segs[seg].bone.is_none() {
                        return Err(SpecError::Invalid {
                            at: self.locate(MU, "segment", &p.segment),
                            message: format!(
                                "muscle `{}` is attached to `{}`, which has no bone",
                                m.name, p.segment
                            ),
                        });
                    }
                    let at = if side == Side::Right {
                        v3(p.at) * MIRROR
                    } else {
                        v3(p.at)
                    };
                    points.push((seg, at, *slice));
                }
                let n = m.slices;
                let radii = (0..n)
                    .map(|i| {
                        let f = i as f64 / (n - 1) as f64;
                        (m.thickness.at(f), m.width.at(f))
                    })
                    .collect();
                let o = v3(m.outward);
                let oi = m.outward_insertion.map(v3).unwrap_or(o);
                let mv = |v: DVec3| if side == Side::Right { v * MIRROR } else { v };
                let prefix = if side == Side::Left { "l_" } else { "r_" };
                muscles.push(MuscleDef {
                    name: format!("{prefix}{}", m.name),
                    points,
                    radii,
                    outward: (mv(o), mv(oi)),
                });
            }
        }
        // Tissue.
        const TI: &str = "tissue.toml";
        let mut tissues = Vec::new();
        let mut tnames: HashMap<String, ()> = HashMap::new();
        for t in &self.tissue.tissue {
            if tnames.insert(t.name.clone(), ()).is_some() {
                return Err(self.duplicate(TI, "name", &t.name));
            }
            let blob = BlobGeom {
                center: v3(t.center),
                axes: rotation_deg(t.rotate),
                radii: v3(t.radii),
            };
            let sides: &[Side] = if t.paired {
                &[Side::Left, Side::Right]
            } else {
                &[Side::Midline]
            };
            for &side in sides {
                let Some(seg) = seg_of(&t.segment, side) else {
                    return Err(self.unknown(
                        TI,
                        "segment",
                        &t.segment,
                        &t.segment,
                        "segment",
                        index.keys(),
                    ));
                };
                let (name, blob) = match side {
                    Side::Left => (format!("l_{}", t.name), blob.clone()),
                    Side::Right => (format!("r_{}", t.name), blob.mirrored()),
                    Side::Midline => (t.name.clone(), blob.clone()),
                };
                tissues.push(TissueDef {
                    name,
                    segment: seg,
                    blob,
                });
            }
        }
        // Markers, in protocol order.
        const MK: &str = "markers.toml";
        let protocol_ids: Vec<&str> = protocol::markers().iter().map(|m| m.id.as_str()).collect();
        let mut given: HashMap<String, (DVec3, Option<usize>)> = HashMap::new();
        let segment_names: Vec<String> = segs.iter().map(|s| s.name.clone()).collect();
        let segment_of = |m: &MarkerItem| -> Result<Option<usize>, SpecError> {
            let Some(name) = &m.on else { return Ok(None) };
            match segs.iter().position(|s| &s.name == name) {
                Some(i) => Ok(Some(i)),
                None => Err(self.unknown(MK, "on", name, name, "segment", segment_names.iter())),
            }
        };
        let mirror_of = |on: Option<usize>| -> Option<usize> {
            let name = segs[on?].name.strip_prefix("l_")?;
            segs.iter().position(|s| s.name == format!("r_{name}"))
        };
        for m in &self.markers.marker {
            if !protocol_ids.contains(&m.id.as_str()) {
                let ids: Vec<String> = protocol_ids.iter().map(|s| s.to_string()).collect();
                return Err(SpecError::UnknownMarker {
                    at: self.locate(MK, "id", &m.id),
                    id: m.id.clone(),
                    hint: closest_name(&m.id, ids.iter(), false),
                });
            }
            if given
                .insert(m.id.clone(), (v3(m.at), segment_of(m)?))
                .is_some()
            {
                return Err(self.duplicate(MK, "id", &m.id));
            }
        }
        let mut markers = Vec::new();
        let mut missing = Vec::new();
        for id in &protocol_ids {
            let at = given.get(*id).copied().or_else(|| {
                id.strip_prefix("r_")
                    .and_then(|rest| given.get(&format!("l_{rest}")))
                    .map(|(p, on)| (*p * MIRROR, mirror_of(*on).or(*on)))
            });
            match at {
                Some((at, on)) => markers.push(MarkerDef {
                    id: id.to_string(),
                    at,
                    on,
                }),
                None => missing.push(id.to_string()),
            }
        }
        if !missing.is_empty() {
            return Err(SpecError::MissingMarkers {
                file: self.dir.join(MK),
                missing,
            });
        }
        self.check_morph(&segs, &muscles, &tissues)?;
        Ok(Resolved {
            segments: segs,
            muscles,
            tissues,
            markers,
            zones,
            morph: self.morph.clone(),
        })
    }

    /// Checks that the morph rules name parts, markers and measurements that exist.
    fn check_morph(
        &self,
        segs: &[SegmentDef],
        muscles: &[MuscleDef],
        tissues: &[TissueDef],
    ) -> Result<(), SpecError> {
        const MO: &str = "morph.toml";
        let ids: Vec<String> = protocol::markers().iter().map(|m| m.id.clone()).collect();
        let marker_ok = |id: &str| ids.iter().any(|m| m == id);
        let seg_names: Vec<String> = segs.iter().map(|s| s.name.clone()).collect();
        let invalid = |field: &str, value: &str, message: String| SpecError::Invalid {
            at: self.locate(MO, field, value),
            message,
        };
        for (seg, list) in &self.morph.joints {
            if !seg_names
                .iter()
                .any(|n| crate::morph::rules::matches(seg, n))
            {
                return Err(self.unknown(MO, seg, seg, seg, "segment", seg_names.iter()));
            }
            if list.len() < 3 {
                return Err(SpecError::Invalid {
                    at: SpecLocation {
                        file: self.dir.join(MO),
                        line: find_line_key(&self.morph_source(), seg),
                        field: seg.clone(),
                    },
                    message: format!(
                        "the joint rule of `{seg}` needs at least three markers, has {}",
                        list.len()
                    ),
                });
            }
            for id in list {
                if !marker_ok(id) {
                    return Err(SpecError::UnknownMarker {
                        at: self.locate(MO, seg, id),
                        id: id.clone(),
                        hint: closest_name(id, ids.iter(), false),
                    });
                }
            }
        }
        for (seg, id) in &self.morph.tips {
            if !seg_names
                .iter()
                .any(|n| crate::morph::rules::matches(seg, n))
            {
                return Err(self.unknown(MO, seg, id, seg, "segment", seg_names.iter()));
            }
            if !marker_ok(id) {
                return Err(SpecError::UnknownMarker {
                    at: self.locate(MO, seg, id),
                    id: id.clone(),
                    hint: closest_name(id, ids.iter(), false),
                });
            }
        }
        for r in &self.morph.scale {
            for id in &r.markers {
                if !marker_ok(id) {
                    return Err(SpecError::UnknownMarker {
                        at: self.locate(MO, "markers", id),
                        id: id.clone(),
                        hint: closest_name(id, ids.iter(), false),
                    });
                }
            }
            let any = |pats: &[String], names: &mut dyn Iterator<Item = &String>| {
                let names: Vec<&String> = names.collect();
                pats.iter()
                    .find(|p| {
                        let bare = p.split('@').next().unwrap_or(p);
                        !names.iter().any(|n| crate::morph::rules::matches(bare, n))
                    })
                    .cloned()
            };
            if let Some(p) = any(&r.segments, &mut seg_names.iter()) {
                return Err(invalid(
                    "name",
                    &r.name,
                    format!("scale rule `{}`: no segment matches `{p}`", r.name),
                ));
            }
            let tnames: Vec<String> = tissues.iter().map(|t| t.name.clone()).collect();
            if let Some(p) = any(&r.tissues, &mut tnames.iter()) {
                return Err(invalid(
                    "name",
                    &r.name,
                    format!("scale rule `{}`: no tissue matches `{p}`", r.name),
                ));
            }
            let mnames: Vec<String> = muscles.iter().map(|m| m.name.clone()).collect();
            if let Some(p) = any(&r.muscles, &mut mnames.iter()) {
                return Err(invalid(
                    "name",
                    &r.name,
                    format!("scale rule `{}`: no muscle matches `{p}`", r.name),
                ));
            }
        }
        // Tissue radii multiply across rules: two rules on one tissue along one direction
        // would scale it twice (a 25 % wider croup became 56 % wider).
        for (i, a) in self.morph.scale.iter().enumerate() {
            for b in &self.morph.scale[i + 1..] {
                let (u, v) = (
                    glam::DVec3::from_array(a.axis),
                    glam::DVec3::from_array(b.axis),
                );
                if u.normalize_or_zero().dot(v.normalize_or_zero()).abs() < 1e-6 {
                    continue;
                }
                for t in tissues {
                    let hit = |r: &crate::morph::ScaleRule| {
                        r.tissues
                            .iter()
                            .any(|p| crate::morph::rules::matches(p, &t.name))
                    };
                    if hit(a) && hit(b) {
                        return Err(invalid(
                            "name",
                            &b.name,
                            format!(
                                "scale rules `{}` and `{}` both scale tissue `{}` along the same direction: list it in one",
                                a.name, b.name, t.name
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    fn morph_source(&self) -> String {
        self.source("morph.toml").to_string()
    }

    fn duplicate(&self, file: &str, field: &str, name: &str) -> SpecError {
        let lines = self.lines_of(file, field, name);
        let mut at = self.locate(file, field, name);
        if lines.len() >= 2 {
            at.line = lines[1];
        }
        SpecError::Duplicate {
            at,
            name: name.to_string(),
            first_line: lines.first().copied().unwrap_or(0),
        }
    }

    fn unknown<'a>(
        &self,
        file: &str,
        field: &str,
        raw: &str,
        name: &str,
        kind: &'static str,
        names: impl Iterator<Item = &'a String>,
    ) -> SpecError {
        SpecError::Unknown {
            at: self.locate(file, field, raw),
            kind,
            name: name.to_string(),
            hint: closest_name(name, names, true),
        }
    }
}

/// Line of the first `key = ...` assignment.
fn find_line_key(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| {
            l.trim_start().starts_with(&format!("{key} ="))
                || l.trim_start().starts_with(&format!("{key}="))
        })
        .map_or(0, |i| i + 1)
}

fn in_range(i: i64, a: i64, b: i64) -> bool {
    (a.min(b)..=a.max(b)).contains(&i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn horse_sources() -> Vec<(String, String)> {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("canonical/horse");
        FILES
            .iter()
            .map(|f| {
                (
                    f.to_string(),
                    std::fs::read_to_string(dir.join(f)).expect("spec file"),
                )
            })
            .collect()
    }

    /// The horse spec with `from` replaced by `to` (once) in `file`.
    fn edited(file: &str, from: &str, to: &str) -> Result<Resolved, SpecError> {
        let mut src = horse_sources();
        let entry = src.iter_mut().find(|(n, _)| n == file).expect("file");
        assert!(
            entry.1.contains(from),
            "test edit `{from}` not found in {file}"
        );
        entry.1 = entry.1.replacen(from, to, 1);
        Spec::parse(Path::new("canonical/horse"), src)?.resolve()
    }

    fn line_of(file: &str, needle: &str) -> usize {
        let src = horse_sources();
        let text = &src.iter().find(|(n, _)| n == file).expect("file").1;
        text.lines()
            .position(|l| l.contains(needle))
            .expect("needle")
            + 1
    }

    #[test]
    fn the_horse_spec_resolves() {
        let r = Spec::parse(Path::new("x"), horse_sources())
            .and_then(|s| s.resolve())
            .expect("ok");
        assert!(r.segments.len() >= 98);
        assert_eq!(r.markers.len(), 89);
        assert_eq!(r.markers[0].id, "muzzle");
        assert_eq!(r.segments.iter().filter(|s| s.parent.is_none()).count(), 1);
        assert_eq!(
            r.segments[0].name, "l6",
            "the root is the last lumbar vertebra"
        );
        // Parents come before children.
        assert!(
            r.segments
                .iter()
                .enumerate()
                .all(|(i, s)| s.parent.is_none_or(|p| p < i))
        );
        // Paired parts are mirror images.
        let l = r
            .segments
            .iter()
            .find(|s| s.name == "l_femur")
            .expect("l_femur");
        let rr = r
            .segments
            .iter()
            .find(|s| s.name == "r_femur")
            .expect("r_femur");
        assert_eq!(l.joint * MIRROR, rr.joint);
        assert!(r.muscles.iter().any(|m| m.name == "r_gluteus_medius"));
    }

    #[test]
    fn a_missing_parent_names_file_line_and_field() {
        let e = edited(
            "skeleton.toml",
            "parent = \"humerus\"",
            "parent = \"humerous\"",
        )
        .expect_err("bad");
        let msg = e.to_string();
        let line = line_of("skeleton.toml", "parent = \"humerus\"");
        assert!(
            msg.contains(&format!("skeleton.toml:{line}: field `parent`")),
            "{msg}"
        );
        assert!(msg.contains("humerous"), "{msg}");
        assert!(msg.contains("did you mean `humerus`"), "{msg}");
    }

    #[test]
    fn a_duplicate_name_is_refused_with_both_lines() {
        let e = edited("skeleton.toml", "name = \"patella\"", "name = \"tibia\"").expect_err("dup");
        match e {
            SpecError::Duplicate {
                at,
                name,
                first_line,
            } => {
                assert_eq!(name, "tibia");
                assert_eq!(at.field, "name");
                assert!(
                    first_line > 0 && at.line > first_line,
                    "{first_line} {}",
                    at.line
                );
            }
            other => panic!("wrong error: {other}"),
        }
    }

    #[test]
    fn a_muscle_on_a_missing_bone_is_refused() {
        let e = edited(
            "muscles.toml",
            "segment = \"tarsus\", at = [0.13, 0.6",
            "segment = \"tarsal\", at = [0.13, 0.6",
        )
        .expect_err("bad");
        let msg = e.to_string();
        assert!(
            msg.contains("muscles.toml:") && msg.contains("field `segment`"),
            "{msg}"
        );
        assert!(msg.contains("`tarsal` is not a defined bone"), "{msg}");
        let e = edited(
            "muscles.toml",
            "segment = \"skull\", at = [0.055",
            "segment = \"ear\", at = [0.055",
        )
        .expect_err("boneless");
        assert!(e.to_string().contains("which has no bone"), "{e}");
    }

    #[test]
    fn a_marker_not_in_the_protocol_is_refused() {
        let e = edited("markers.toml", "id = \"l_stifle\"", "id = \"l_stiffle\"").expect_err("bad");
        let msg = e.to_string();
        assert!(
            msg.contains("markers.toml:")
                && msg.contains("`l_stiffle` is not in the marker protocol"),
            "{msg}"
        );
        assert!(msg.contains("did you mean `l_stifle`"), "{msg}");
    }

    #[test]
    fn a_marker_on_a_segment_that_does_not_exist_is_refused() {
        let e = edited(
            "markers.toml",
            "id = \"l_olecranon\"\n",
            "id = \"l_olecranon\"\non = \"l_radus\"\n",
        )
        .expect_err("bad");
        let msg = e.to_string();
        assert!(
            msg.contains("markers.toml:") && msg.contains("`l_radus` is not a defined segment"),
            "{msg}"
        );
        assert!(msg.contains("did you mean `radius`"), "{msg}");
    }

    #[test]
    fn a_left_marker_on_its_bone_puts_its_mirror_on_the_right_one() {
        let r = edited(
            "markers.toml",
            "id = \"l_olecranon\"\n",
            "id = \"l_olecranon\"\non = \"l_radius\"\n",
        )
        .unwrap();
        let on = |id: &str| {
            let m = r.markers.iter().find(|m| m.id == id).unwrap();
            m.on.map(|s| r.segments[s].name.as_str())
        };
        assert_eq!(on("l_olecranon"), Some("l_radius"));
        assert_eq!(on("r_olecranon"), Some("r_radius"));
        assert_eq!(on("l_stifle"), None);
    }

    #[test]
    fn missing_markers_are_listed() {
        let e = edited(
            "markers.toml",
            "[[marker]]\nid = \"tail_base\"\nat = [0.0, 1.5, -0.63]\n",
            "",
        )
        .expect_err("bad");
        assert!(e.to_string().contains("tail_base"), "{e}");
    }

    #[test]
    fn a_malformed_number_names_its_line() {
        let e =
            edited("tissue.toml", "radii = [0.3, 0.34,", "radii = [0.3, 0.3.4,").expect_err("bad");
        let line = line_of("tissue.toml", "radii = [0.3, 0.34,");
        assert!(
            e.to_string().contains(&format!("tissue.toml:{line}")),
            "{e}"
        );
        assert!(e.to_string().contains("radii"), "{e}");
    }

    #[test]
    fn an_unknown_zone_is_refused() {
        let e = edited("skeleton.toml", "zone = \"head\"", "zone = \"haed\"").expect_err("bad");
        assert!(
            e.to_string().contains("`haed` is not a defined zone"),
            "{e}"
        );
    }
}
