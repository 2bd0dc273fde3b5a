//! Proportions that hold across breeds, for a tape sheet's entries: each plausible on its
//! own (the ranges of [`super::PLAUSIBLE_RANGES`]) may still not fit the others (a swapped
//! digit, a measurement taken at the wrong landmark, a unit slip inside the range). A
//! ratio of two entries outside what horses from a miniature pony to a draft show points
//! at one of them; the entry in the most broken ratios, and in the fewest kept ones, is the
//! likely culprit. Orderings no horse breaks (a knee above an elbow, a girth under twice
//! the chest's width) are contradictions: no morph can fit them.

/// One ratio between two tape measurements and the range horses show.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Proportion {
    /// The measurement on top.
    pub of: &'static str,
    /// The one below.
    pub to: &'static str,
    /// Smallest ratio of a horse.
    pub min: f64,
    /// Largest.
    pub max: f64,
    /// Where the bounds come from (horse-anatomy.md sections and tags).
    pub basis: &'static str,
}

const fn p(
    of: &'static str,
    to: &'static str,
    min: f64,
    max: f64,
    basis: &'static str,
) -> Proportion {
    Proportion {
        of,
        to,
        min,
        max,
        basis,
    }
}

/// The proportions checked. The breed values are those of horse-anatomy.md §2.6 (pony [D],
/// riding horse [R], Percheron [S]/[D]) and the canon of §2.5 [S]; each range spans them
/// with a margin, and spans the canonical and canter's synthetic horses of random
/// proportions (`canter synth --preset random`, 40 seeds). They are informed defaults
/// ([D]), not measured spreads: tighten them when breed data arrive (§7: Brooks et al.
/// 2010, 35 measurements of 1,215 horses of 65 breeds).
#[rustfmt::skip]
pub const PROPORTIONS: [Proportion; 18] = [
    p("croup_height", "withers_height", 0.95, 1.07, "§2.3 [S] near isometry (b 0.949); §2.6 pony 1.01, riding 0.99-1.02, draft 1.0"),
    p("hip_height", "croup_height", 0.84, 0.97, "[D] the point of hip a little below the croup; canonical 0.90"),
    p("shoulder_point_height", "withers_height", 0.58, 0.78, "[D] 0.6-0.65 WH; canonical 0.71"),
    p("knee_height", "withers_height", 0.23, 0.35, "[D] about 0.3 WH; pony 0.26"),
    p("chest_depth", "withers_height", 0.40, 0.54, "[D] 0.45-0.5 WH"),
    p("body_length", "withers_height", 0.93, 1.22, "§2.6 riding 1.0-1.03 [R], pony 1.08 [D], draft 1.04-1.07 [S]"),
    p("heart_girth", "withers_height", 1.08, 1.45, "§2.6 riding 1.18 [R], pony 1.32 [D], draft 1.22-1.29 [S]"),
    p("chest_width", "withers_height", 0.22, 0.38, "§2.6 riding 0.26 [R], pony 0.29 [D], draft 0.33 [D]"),
    p("hip_width", "withers_height", 0.29, 0.49, "§2.6 riding 0.33 [R], pony 0.35 [D], draft 0.39 [D]"),
    p("head_length", "withers_height", 0.33, 0.50, "§2.5 [S] 2.5 heads to the withers; §2.6 pony 0.41, riding 0.36-0.38, draft 0.39"),
    p("neck_length", "withers_height", 0.44, 0.66, "§2.6 pony 0.49 [D], riding 0.49-0.55 [R], draft 0.48 [D]"),
    p("fore_cannon_circumference", "withers_height", 0.105, 0.16, "§2.6 riding 0.12-0.13 [R], pony 0.137 [D], draft 0.14-0.15 [S]"),
    p("hock_height", "head_length", 0.65, 1.2, "§2.5 [S] point of hock to the ground about one head"),
    p("shoulder_length", "head_length", 0.8, 1.2, "§2.5 [S] withers to point of shoulder about one head"),
    p("croup_width", "hip_width", 0.85, 1.15, "[D] trochanters about as wide as the tubera coxae"),
    p("croup_length", "body_length", 0.29, 0.42, "§2.6 [R] pelvis 0.50-0.54 of 1.65 m; canonical 0.36"),
    p("head_width", "head_length", 0.27, 0.42, "§3 [S] Darehshori 20.4 of 55.3 cm (0.37); canonical 0.32"),
    p("neck_circumference", "heart_girth", 0.42, 0.62, "§3 [S] Criollo throat 73-78 cm; [D] mid-neck about half the girth"),
];

/// Pairs no horse puts the other way round: the first is always the larger.
const ORDER: [(&str, &str, &str); 7] = [
    (
        "withers_height",
        "chest_depth",
        "the chest hangs below the withers, not below the ground",
    ),
    (
        "withers_height",
        "shoulder_point_height",
        "the point of shoulder is below the withers",
    ),
    (
        "shoulder_point_height",
        "elbow_height",
        "the elbow is below the point of shoulder",
    ),
    ("elbow_height", "knee_height", "the knee is below the elbow"),
    (
        "hip_height",
        "stifle_height",
        "the stifle is below the point of hip",
    ),
    (
        "stifle_height",
        "hock_height",
        "the hock is below the stifle",
    ),
    (
        "body_length",
        "croup_length",
        "the croup is part of the body's length",
    ),
];

/// An entry that does not fit the sheet's others.
#[derive(Clone, Debug, PartialEq)]
pub struct Misfit {
    /// The likely culprit's id.
    pub id: &'static str,
    /// What it breaks: each broken ratio with its value and the range of horses.
    pub reason: String,
}

/// The entries of `sheet` (metres, protocol order) that break the [`PROPORTIONS`], culprits
/// first: the entry in the most broken ratios (ties: the fewest kept), then the ratios it
/// explains are set aside and the rest looked at again.
pub fn misfits(sheet: &[Option<f64>]) -> Vec<Misfit> {
    let value = |id: &str| {
        let k = crate::protocol::tape().iter().position(|t| t.id == id)?;
        sheet.get(k).copied().flatten().filter(|v| *v > 0.0)
    };
    let ratio = |r: &Proportion| Some(value(r.of)? / value(r.to)?);
    let mut broken: Vec<(&Proportion, f64)> = PROPORTIONS
        .iter()
        .filter_map(|r| ratio(r).map(|x| (r, x)))
        .filter(|(r, x)| !(r.min..=r.max).contains(x))
        .collect();
    let kept = |id: &str| {
        PROPORTIONS
            .iter()
            .filter(|r| {
                (r.of == id || r.to == id) && ratio(r).is_some_and(|x| (r.min..=r.max).contains(&x))
            })
            .count()
    };
    let mut out = Vec::new();
    while !broken.is_empty() {
        let mut suspects: Vec<&'static str> =
            broken.iter().flat_map(|(r, _)| [r.of, r.to]).collect();
        suspects.sort_unstable();
        suspects.dedup();
        let count = |id: &str| {
            broken
                .iter()
                .filter(|(r, _)| r.of == id || r.to == id)
                .count()
        };
        let Some(culprit) = suspects
            .iter()
            .copied()
            .max_by_key(|id| (count(id), std::cmp::Reverse(kept(id))))
        else {
            break;
        };
        // A ratio broken alone cannot say which of its two is wrong: both are named.
        let twin = suspects.iter().copied().find(|id| {
            *id != culprit
                && count(id) == count(culprit)
                && broken
                    .iter()
                    .any(|(r, _)| [r.of, r.to] == [culprit, *id] || [r.to, r.of] == [culprit, *id])
        });
        let (mine, rest): (Vec<_>, Vec<_>) = broken
            .into_iter()
            .partition(|(r, _)| r.of == culprit || r.to == culprit);
        let said: Vec<String> = mine
            .iter()
            .map(|(r, x)| {
                let other = if r.of == culprit { r.to } else { r.of };
                format!(
                    "{} / {} = {x:.2} beside {other} {:.1} cm (horses {:.2}-{:.2})",
                    r.of,
                    r.to,
                    value(other).unwrap_or(0.0) * 100.0,
                    r.min,
                    r.max
                )
            })
            .collect();
        let reason = format!(
            "does not fit the others: {}; check it, or the landmark it was taken at",
            said.join("; ")
        );
        if let Some(twin) = twin {
            out.push(Misfit {
                id: twin,
                reason: format!("or {culprit}: {reason}"),
            });
            out.push(Misfit {
                id: culprit,
                reason: format!("or {twin}: {reason}"),
            });
        } else {
            out.push(Misfit {
                id: culprit,
                reason,
            });
        }
        broken = rest;
    }
    out
}

/// Two entries no horse has together.
#[derive(Clone, Debug, PartialEq)]
pub struct Contradiction {
    /// The two measurements' ids.
    pub ids: [&'static str; 2],
    /// What is wrong, naming both with their values.
    pub message: String,
}

/// The first pair of entries of `sheet` that no horse has (a knee above the elbow, a girth
/// under twice the chest's width); `None` when there is none.
pub fn contradiction(sheet: &[Option<f64>]) -> Option<Contradiction> {
    let value = |id: &str| {
        let k = crate::protocol::tape().iter().position(|t| t.id == id)?;
        sheet.get(k).copied().flatten()
    };
    for (high, low, why) in ORDER {
        if let (Some(h), Some(l)) = (value(high), value(low))
            && l >= h
        {
            return Some(Contradiction {
                ids: [low, high],
                message: format!(
                    "{low} {:.1} cm is not less than {high} {:.1} cm: {why}; one of the two rows is wrong",
                    l * 100.0,
                    h * 100.0
                ),
            });
        }
    }
    if let (Some(g), Some(w)) = (value("heart_girth"), value("chest_width"))
        && g < 2.0 * w
    {
        return Some(Contradiction {
            ids: ["heart_girth", "chest_width"],
            message: format!(
                "heart_girth {:.1} cm is less than twice chest_width {:.1} cm: a tape around the chest is longer than twice its width; one of the two rows is wrong",
                g * 100.0,
                w * 100.0
            ),
        });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sheet(values: &[(&str, f64)]) -> Vec<Option<f64>> {
        crate::protocol::tape()
            .iter()
            .map(|t| values.iter().find(|(id, _)| *id == t.id).map(|(_, v)| *v))
            .collect()
    }

    /// horse-anatomy.md §2.6's three breed sets.
    fn breeds() -> [Vec<Option<f64>>; 3] {
        crate::input::testutil::BREED_SETS.map(sheet)
    }

    #[test]
    fn the_reference_breeds_fit_every_proportion() {
        for s in breeds() {
            assert!(misfits(&s).is_empty(), "{:?}", misfits(&s));
            assert_eq!(contradiction(&s), None);
        }
    }

    #[test]
    fn a_withers_height_typed_18_cm_high_is_the_culprit() {
        let mut s = breeds()[1].clone();
        s[0] = Some(1.81);
        let m = misfits(&s);
        assert_eq!(m.len(), 1, "{m:?}");
        assert_eq!(m[0].id, "withers_height");
        assert!(
            m[0].reason.contains("croup_height / withers_height = 0.91"),
            "{}",
            m[0].reason
        );
    }

    #[test]
    fn a_ratio_broken_alone_names_both_of_its_entries() {
        let mut s = breeds()[1].clone();
        // The croup 12 % high breaks croup / withers and nothing else.
        s[1] = Some(1.64 * 1.12);
        let ids: Vec<&str> = misfits(&s).iter().map(|m| m.id).collect();
        assert_eq!(ids.len(), 2, "{ids:?}");
        assert!(ids.contains(&"croup_height") && ids.contains(&"withers_height"));
    }

    #[test]
    fn a_girth_under_twice_the_chest_and_a_knee_above_the_elbow_are_contradictions() {
        let mut s = breeds()[0].clone();
        s[10] = Some(0.55);
        let c = contradiction(&s).expect("contradiction");
        assert_eq!(c.ids, ["heart_girth", "chest_width"]);
        let e = c.message;
        assert!(
            e.contains("heart_girth 55.0 cm") && e.contains("chest_width 30.0 cm"),
            "{e}"
        );
        let s = sheet(&[("elbow_height", 0.5), ("knee_height", 0.6)]);
        let c = contradiction(&s).expect("knee");
        assert!(c.message.starts_with("knee_height 60.0 cm"), "{c:?}");
        assert_eq!(c.ids, ["knee_height", "elbow_height"]);
    }
}
