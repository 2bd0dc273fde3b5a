//! The posture table of docs/morph.md: every named posture and 20 random ones, each on a
//! synthetic target whose skin is built anew from its posed components, morphed from its
//! 89 markers (1 mm noise) and compared with its truth: marker r.m.s., joint angle error,
//! skin distance both ways, skin quality and flags.
//!
//! `cargo run --release --example posture [-- --random N] [-- --only NAME] [-- --preset P]
//! [-- --seed N] [-- --coarse F] [-- --moved] [-- --smoothing L] [-- --noise MM] [-- --debug]` (`--only`:
//! the cases whose name starts so; `--preset`, `--seed`: every case's instead of its own;
//! `--coarse`: the truth's skin on a grid F times the spec's, as tests/posture.rs builds
//! it; `--moved`: each target again with one marker moved 8 cm, and whether it is
//! flagged; `--smoothing`: the skin interpolants' smoothing, `SkinOptions::smoothing`
//! (the morph's default, `MORPH_SMOOTHING`, unless given);
//! `--noise`: the markers' noise in mm (1 unless given);
//! `--debug`: the worst joints, lengths, leave-one-out residuals and where the skin tears)

use canter::morph::skin::{SkinOptions, SkinRbf};
use canter::morph::skin_quality::{SkinCheck, TEAR_RATIO};
use canter::synth::posture::{NAMES, Posture};
use canter::synth::{Preset, Rng, SkinSource, SynthOptions, synth_posed};
use glam::DVec3;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let randoms: u64 = value("--random").map_or(Ok(20), |v| v.parse())?;
    let only = value("--only");
    let root = env!("CARGO_MANIFEST_DIR");
    let canonical = canter::glb::read(&std::fs::read(format!("{root}/canonical/horse.glb"))?)?;
    let spec = canter::spec::Spec::load(std::path::Path::new(&format!("{root}/canonical/horse")))?;
    let resolved = spec.resolve()?;
    let mut source = SkinSource::new(&resolved, &spec.creature.skin);
    source.cell *= value("--coarse").map_or(Ok(1.0), |v| v.parse::<f64>())?;
    let preset_override: Option<Preset> = value("--preset")
        .map(|v| v.parse().map_err(anyhow::Error::msg))
        .transpose()?;
    let seed_override: Option<u64> = value("--seed").map(|v| v.parse()).transpose()?;
    let smoothing: f64 =
        value("--smoothing").map_or(Ok(canter::morph::skin::MORPH_SMOOTHING), |v| v.parse())?;
    let noise_mm: f64 = value("--noise").map_or(Ok(1.0), |v| v.parse())?;
    let rbf = SkinRbf::new(
        &canonical,
        SkinOptions {
            smoothing,
            ..SkinOptions::paper(&canonical)
        },
    )?;
    let presets = [Preset::Riding, Preset::Pony, Preset::Draft, Preset::Random];
    let mut cases: Vec<(String, Posture, Preset, u64)> = NAMES
        .iter()
        .chain(["walk:0.1", "walk:0.35", "walk:0.6", "walk:0.85", "standing"].iter())
        .enumerate()
        .map(|(k, n)| {
            let p = Posture::named(n, &canonical).map_err(anyhow::Error::msg)?;
            Ok((n.to_string(), p, presets[k % presets.len()], 1 + k as u64))
        })
        .collect::<anyhow::Result<_>>()?;
    for k in 0..randoms {
        let mut rng = Rng::new(1000 + k);
        cases.push((
            format!("random {k}"),
            Posture::random(&mut rng),
            Preset::Random,
            100 + k,
        ));
    }
    println!(
        "| posture | preset | marker r.m.s. % | joint angle max ° (segment) | joint angle r.m.s. ° | skin mean % | skin p99 % | torn | new folds | max edge ratio | flagged | joint angle max °, segments carrying 2+ markers |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, posture, preset, seed) in cases {
        if only.as_ref().is_some_and(|o| !name.starts_with(o.as_str())) {
            continue;
        }
        let o = SynthOptions {
            preset: preset_override.unwrap_or(preset),
            seed: seed_override.unwrap_or(seed),
            noise: noise_mm * 1e-3,
            scale: 1.0,
        };
        let preset = o.preset;
        let s = synth_posed(&canonical, source, &o, &posture).map_err(anyhow::Error::msg)?;
        let pts: Vec<_> = s.markers.iter().map(|p| Some(*p)).collect();
        let run = canter::report::morph_input(
            &canonical,
            &rbf,
            &canter::report::Input::Markers(pts.clone()),
            &name,
            0.0,
        )?;
        let truth = canter::report::compare_to_truth(&run.morph.model, &s.truth, &canonical);
        if args.iter().any(|a| a == "--debug") {
            let got = canter::morph::posture::joint_angles(&run.morph.model, &canonical);
            let want = canter::morph::posture::joint_angles(&s.truth, &canonical);
            let err = canter::morph::posture::turn_errors(&run.morph.model, &s.truth, &canonical);
            for ((g, w), e) in got.iter().zip(&want).zip(&err) {
                if *e > 3.0 {
                    println!(
                        "  {:14} err {:5.1}  got f{:6.1} y{:6.1} r{:6.1}  true f{:6.1} y{:6.1} r{:6.1}",
                        g.segment,
                        e,
                        g.flex_deg,
                        g.yaw_deg,
                        g.roll_deg,
                        w.flex_deg,
                        w.yaw_deg,
                        w.roll_deg
                    );
                }
            }
            // Segment lengths (joint to its farthest child's joint) 3 % or more off the truth's.
            let bone = |c: &canter::model::Canonical, i: usize| {
                c.segments
                    .iter()
                    .filter(|x| x.parent == Some(i))
                    .map(|x| {
                        x.world_from_segment
                            .translation
                            .distance(c.segments[i].world_from_segment.translation)
                    })
                    .fold(0.0, f64::max)
            };
            for (i, m) in run.morph.model.segments.iter().enumerate() {
                let (a, b) = (bone(&run.morph.model, i), bone(&s.truth, i));
                if b > 0.0 && (a / b - 1.0).abs() > 0.03 {
                    println!("  length {:14} {:+.1} %", m.name, 100.0 * (a / b - 1.0));
                }
            }
            let comp = canter::morph::from_markers(
                &canonical,
                &s.markers.iter().map(|p| Some(*p)).collect::<Vec<_>>(),
            )?;
            println!(
                "  components' markers r.m.s. {:.2} % (the skin's {:.2} %)",
                100.0 * comp.marker_rms() / s.truth.body_length(),
                run.report.rms_marker_error_pct
            );
            for r in run.report.markers.iter().filter(|r| r.residual_m > 0.02) {
                println!("  marker {:24} {:.1} cm", r.id, r.residual_m * 100.0);
            }
            let mut loo: Vec<(f64, &str)> = run
                .report
                .markers
                .iter()
                .filter_map(|r| r.loo_residual_m.map(|l| (l, r.id.as_str())))
                .collect();
            loo.sort_by(|a, b| b.0.total_cmp(&a.0));
            let worst: Vec<String> = loo
                .iter()
                .take(4)
                .map(|(l, id)| format!("{id} {:.1} cm", l * 100.0))
                .collect();
            println!("  leave-one-out worst: {}", worst.join(", "));
            for r in run.report.markers.iter().filter(|r| r.flagged) {
                println!("  flagged {}: {}", r.id, r.reason.as_deref().unwrap_or(""));
            }
            torn_edges_by_place(&canonical, &run.morph.model.skin.mesh.positions);
        }
        let q = run.report.skin_quality;
        let (angle, dist) = truth.as_ref().map_or((None, None), |t| {
            (t.joint_angle_deg.clone(), t.skin_distance_pct)
        });
        let carried = truth.as_ref().and_then(|t| t.carried_angle_deg.clone());
        println!(
            "| {name} | {preset:?} | {:.2} | {} | {} | {} | {} | {} | {} | {:.2} | {} | {} |",
            run.report.rms_marker_error_pct,
            angle
                .as_ref()
                .map_or("-".into(), |a| format!("{:.1} ({})", a.worst.1, a.worst.0)),
            angle
                .as_ref()
                .map_or("-".into(), |a| format!("{:.1}", a.rms)),
            dist.map_or("-".into(), |d| format!("{:.2}", d.mean)),
            dist.map_or("-".into(), |d| format!("{:.2}", d.p99)),
            q.torn_edges,
            q.new_folds,
            q.max_edge_ratio,
            run.report.flagged.join(" "),
            carried.map_or("-".into(), |a| format!("{:.1} ({})", a.worst.1, a.worst.0)),
        );
        if args.iter().any(|a| a == "--moved") {
            // One marker moved 8 cm (which one and where to from the seed): is it found?
            let mut rng = Rng::new(7 + seed);
            let k = (seed as usize * 37) % pts.len();
            let dir = DVec3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            )
            .normalize_or(DVec3::X);
            let mut moved = pts.clone();
            moved[k] = moved[k].map(|p| p + dir * 0.08);
            let run = canter::report::morph_input(
                &canonical,
                &rbf,
                &canter::report::Input::Markers(moved),
                &name,
                0.0,
            )?;
            let id = &canonical.markers[k].id;
            let others: Vec<&String> = run.report.flagged.iter().filter(|f| *f != id).collect();
            println!(
                "  moved {id}: {}; others flagged: {}",
                if run.report.flagged.contains(id) {
                    "flagged"
                } else {
                    "NOT flagged"
                },
                others.len()
            );
        }
    }
    Ok(())
}

/// Where the torn edges and new folds are (`--debug`): their vertices, counted by zone.
fn torn_edges_by_place(canonical: &canter::model::Canonical, positions: &[glam::DVec3]) {
    let seen = SkinCheck::new(&canonical.skin.mesh).inspect(positions, TEAR_RATIO, true);
    let mut count = std::collections::BTreeMap::new();
    for &v in &seen.suspects {
        let zone = canonical.skin.zone[v as usize] as usize;
        let at = canonical.skin.mesh.positions[v as usize];
        let e = count
            .entry(canonical.zones[zone].name.as_str())
            .or_insert((0, glam::DVec3::ZERO));
        e.0 += 1;
        e.1 += at;
    }
    // Where on the canonical (its rest pose, metres) each zone's suspects sit, on average.
    for (zone, (n, sum)) in count {
        let at = sum / n as f64;
        println!(
            "  torn or folded: {n:4} vertices in zone {zone} about ({:.2}, {:.2}, {:.2})",
            at.x, at.y, at.z
        );
    }
}
