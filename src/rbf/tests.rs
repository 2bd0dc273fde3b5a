use super::*;
use proptest::prelude::*;

fn cloud(n: usize, seed: u64) -> Vec<DVec3> {
    let mut rng = crate::synth::Rng::new(seed);
    (0..n)
        .map(|_| {
            DVec3::new(
                rng.uniform(-1.2, 1.2),
                rng.uniform(0.0, 1.7),
                rng.uniform(-0.4, 0.4),
            )
        })
        .collect()
}

fn field(p: DVec3) -> DVec3 {
    DVec3::new((p.x * 2.0).sin() + p.y, p.x * p.z - 0.3, (p.y - p.z).cos())
}

/// The sum written out, one term at a time: what the fast evaluator must agree with.
fn naive(r: &Rbf, p: DVec3) -> DVec3 {
    r.centres
        .iter()
        .zip(&r.weights)
        .map(|(c, w)| *w * r.kernel.eval(p.distance(*c)))
        .sum::<DVec3>()
        + r.affine_at(p)
}

const KERNELS: [Kernel; 4] = [
    Kernel::Soliton(0.3),
    Kernel::Gaussian(0.3),
    Kernel::Multiquadric(0.3),
    Kernel::InverseMultiquadric(0.3),
];

#[test]
fn interpolates_its_values_for_every_kernel() {
    let c = cloud(120, 1);
    let v: Vec<DVec3> = c.iter().map(|p| field(*p)).collect();
    for k in KERNELS {
        for affine in [true, false] {
            let r = Rbf::fit(&c, &v, k, affine).unwrap();
            let got = r.evaluate(&c);
            let worst = got
                .iter()
                .zip(&v)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f64::max);
            assert!(worst < 1e-8, "{k:?} affine {affine}: worst {worst:e}");
        }
    }
}

#[test]
fn affine_part_reproduces_affine_fields_and_side_conditions_hold() {
    let c = cloud(60, 2);
    let m = glam::DMat3::from_cols_array(&[1.1, 0.2, -0.3, 0.0, 0.9, 0.1, 0.05, -0.2, 1.3]);
    let t = DVec3::new(0.1, -0.2, 0.3);
    let v: Vec<DVec3> = c.iter().map(|p| m * *p + t - *p).collect();
    for k in KERNELS {
        let r = Rbf::fit(&c, &v, k, true).unwrap();
        // An affine displacement is carried by L alone: every c_i is zero.
        let wmax = r.weights.iter().map(|w| w.length()).fold(0.0, f64::max);
        assert!(wmax < 1e-7, "{k:?}: weights up to {wmax:e}");
        let p = DVec3::new(3.0, -2.0, 5.0);
        assert!(r.at(p).distance(m * p + t - p) < 1e-7);
        let v2: Vec<DVec3> = c.iter().map(|p| field(*p)).collect();
        let r2 = Rbf::fit(&c, &v2, k, true).unwrap();
        let sum: DVec3 = r2.weights.iter().sum();
        let moment = r2
            .weights
            .iter()
            .zip(&c)
            .fold(glam::DMat3::ZERO, |acc, (w, p)| {
                acc + glam::DMat3::from_cols(*w * p.x, *w * p.y, *w * p.z)
            });
        assert!(sum.length() < 1e-9, "Σc = {sum}");
        assert!(
            moment.to_cols_array().iter().all(|x| x.abs() < 1e-9),
            "Σ c ⊗ p = {moment}"
        );
    }
}

#[test]
fn fast_evaluation_matches_the_sum_written_out() {
    let c = cloud(300, 3);
    let v: Vec<DVec3> = c.iter().map(|p| field(*p)).collect();
    let pts = cloud(2000, 4);
    for k in KERNELS {
        let r = Rbf::fit(&c, &v, k, true).unwrap();
        let fast = r.evaluate(&pts);
        for (p, f) in pts.iter().zip(&fast) {
            let n = naive(&r, *p);
            assert!(
                f.distance(n) <= 1e-12 * n.length().max(1.0),
                "{k:?} at {p}: {f} vs {n}"
            );
        }
    }
}

#[test]
fn duplicate_centres_are_an_error_naming_them() {
    let mut c = cloud(20, 5);
    c[13] = c[4];
    let v = vec![DVec3::ONE; 20];
    match Rbf::fit(&c, &v, Kernel::Soliton(0.3), true) {
        Err(RbfError::Duplicate { a: 4, b: 13, .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn coplanar_centres_need_no_affine_part() {
    let c: Vec<DVec3> = cloud(30, 6)
        .into_iter()
        .map(|p| DVec3::new(p.x, p.y, 0.2))
        .collect();
    let v: Vec<DVec3> = c.iter().map(|p| field(*p)).collect();
    for k in KERNELS {
        assert_eq!(
            Rbf::fit(&c, &v, k, true).unwrap_err(),
            RbfError::Coplanar,
            "{k:?}"
        );
        let r = Rbf::fit(&c, &v, k, false).unwrap();
        assert!(r.at(c[7]).distance(v[7]) < 1e-8);
    }
}

#[test]
fn bad_inputs_are_errors_not_nans() {
    let c = cloud(10, 7);
    let mut v = vec![DVec3::ONE; 10];
    assert!(matches!(
        Rbf::fit(&c[..3], &v[..3], Kernel::Soliton(0.3), true),
        Err(RbfError::TooFewCentres { got: 3, need: 4 })
    ));
    v[2].y = f64::NAN;
    assert_eq!(
        Rbf::fit(&c, &v, Kernel::Soliton(0.3), true).unwrap_err(),
        RbfError::NotFinite { index: 2 }
    );
    let sys = RbfSystem::new(&c, Kernel::Soliton(0.3), true).unwrap();
    assert!(matches!(sys.solve(&v[..4]), Err(RbfError::Mismatch { .. })));
}

#[test]
fn near_duplicates_under_a_wide_gaussian_are_regularised_not_nan() {
    // Centres 1e-7 m apart under a 2 m Gaussian: K is numerically singular.
    let mut c = cloud(40, 8);
    c[1] = c[0] + DVec3::splat(1e-7);
    let v: Vec<DVec3> = c.iter().map(|p| field(*p)).collect();
    match Rbf::fit(&c, &v, Kernel::Gaussian(2.0), true) {
        Ok(r) => {
            assert!(r.evaluate(&c).iter().all(|p| p.is_finite()));
        }
        Err(e) => assert!(matches!(e, RbfError::Singular { .. }), "{e:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn any_well_spread_cloud_interpolates(seed in 0u64..10_000, n in 5usize..80, s in 0.05f64..1.0) {
        let c = cloud(n, seed);
        // Keep centres at least 1 mm apart so the systems stay well posed.
        let mut kept: Vec<DVec3> = Vec::new();
        for p in c {
            if kept.iter().all(|q| q.distance(p) > 1e-3) {
                kept.push(p);
            }
        }
        prop_assume!(kept.len() >= 5);
        let v: Vec<DVec3> = kept.iter().map(|p| field(*p)).collect();
        let r = Rbf::fit(&kept, &v, Kernel::Soliton(s), true).unwrap();
        for (p, want) in kept.iter().zip(&v) {
            prop_assert!(r.at(*p).distance(*want) < 1e-6);
        }
        prop_assert!(r.evaluate(&cloud(50, seed + 1)).iter().all(|p| p.is_finite()));
    }
}

#[test]
fn linear_map_matches_solve_and_evaluate() {
    let centres: Vec<DVec3> = (0..40)
        .map(|i| {
            let t = i as f64;
            DVec3::new((t * 0.37).sin(), (t * 0.73).cos(), (t * 0.11).sin() * 0.5)
        })
        .collect();
    let values: Vec<DVec3> = centres
        .iter()
        .map(|p| DVec3::new(p.y * p.z, p.x + 0.3, (2.0 * p.x).sin()))
        .collect();
    let points: Vec<DVec3> = (0..700)
        .map(|i| {
            let t = i as f64 * 0.01;
            DVec3::new(t.sin(), (1.3 * t).cos(), 0.2 * t.cos())
        })
        .collect();
    for kernel in [Kernel::Soliton(0.6), Kernel::Multiquadric(0.5)] {
        let system = RbfSystem::new(&centres, kernel, true).unwrap();
        let direct = system.solve(&values).unwrap().evaluate(&points);
        let eye = faer::Mat::<f64>::identity(centres.len(), centres.len());
        let m = system.linear_map(&points, eye.as_ref()).unwrap();
        for (i, d) in direct.iter().enumerate() {
            let mut v = DVec3::ZERO;
            for (j, val) in values.iter().enumerate() {
                v += *val * m[(i, j)];
            }
            assert!(v.distance(*d) < 1e-9, "{kernel:?} point {i}: {v} vs {d}");
        }
    }
}

#[test]
fn single_precision_is_within_its_bound_of_double() {
    // Far from the origin, as a digitizer frame in millimetres would put the points.
    let offset = DVec3::new(1200.0, -800.0, 450.0);
    let c: Vec<DVec3> = cloud(300, 7).iter().map(|p| *p + offset).collect();
    let v: Vec<DVec3> = c.iter().map(|p| field(*p - offset)).collect();
    let pts: Vec<DVec3> = cloud(2000, 8).iter().map(|p| *p + offset).collect();
    for k in KERNELS {
        let r = Rbf::fit(&c, &v, k, true).unwrap();
        let bound = 3e-7
            * r.weights()
                .iter()
                .map(|w| w.abs().max_element())
                .sum::<f64>();
        let exact = r.evaluate(&pts);
        let single = r.evaluate_with(&pts, Precision::Single);
        let worst = exact
            .iter()
            .zip(&single)
            .map(|(a, b)| (*a - *b).abs().max_element())
            .fold(0.0, f64::max);
        assert!(worst <= bound, "{k:?}: {worst:e} beyond {bound:e}");
        // Not the same code path in disguise: single precision does differ.
        assert!(worst > 0.0, "{k:?}");
    }
}

/// A strip of skin-like centres 2 cm apart along x, every one still but one in the middle
/// pushed 3 cm along it, past its still neighbour (the point of the elbow swinging back
/// into the chest's skin behind it): the exact interpolant must pass through both and
/// fold the strip over; the smoothing one spreads the push and keeps the strip's order.
#[test]
fn smoothing_spreads_a_push_between_close_centres_instead_of_folding_the_strip() {
    // The strip, and four still centres off it for the affine part.
    let centres: Vec<DVec3> = (0..41)
        .map(|i| DVec3::new(-0.4 + 0.02 * i as f64, 0.0, 0.0))
        .chain([DVec3::Y, -DVec3::Y, DVec3::Z, -DVec3::Z].map(|d| d * 0.3))
        .collect();
    let values: Vec<DVec3> = (0..45)
        .map(|i| match i {
            20 => DVec3::new(0.03, 0.0, 0.0),
            _ => DVec3::ZERO,
        })
        .collect();
    let kernel = Kernel::Soliton(0.27);
    // How the strip's points along its axis end up: the smallest step between
    // neighbours, negative where the order reverses (a fold).
    let smallest_step = |r: &Rbf| {
        let xs: Vec<f64> = (0..=800)
            .map(|k| {
                let p = DVec3::new(-0.4 + 0.001 * k as f64, 0.0, 0.0);
                p.x + r.at(p).x
            })
            .collect();
        xs.windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min)
            / 0.001
    };
    let exact = RbfSystem::new(&centres, kernel, true)
        .and_then(|s| s.solve(&values))
        .expect("exact");
    let none = RbfSystem::smoothing(&centres, kernel, true, &[0.0; 45])
        .and_then(|s| s.solve(&values))
        .expect("no smoothing");
    assert_eq!(
        exact.at(DVec3::new(0.013, 0.0, 0.0)),
        none.at(DVec3::new(0.013, 0.0, 0.0))
    );
    let smooth = RbfSystem::smoothing(&centres, kernel, true, &[0.1; 45])
        .and_then(|s| s.solve(&values))
        .expect("smoothing");
    let (e, s) = (smallest_step(&exact), smallest_step(&smooth));
    assert!(
        e < 0.0,
        "the exact interpolant folds the strip: smallest step {e}"
    );
    assert!(
        s > 0.3,
        "the smoothing interpolant keeps it in order: smallest step {s}"
    );
    // Away from the pull the strip still stands where it was.
    assert!(smooth.at(DVec3::new(-0.35, 0.0, 0.0)).length() < 2e-3);
    assert!(matches!(
        RbfSystem::smoothing(&centres, kernel, true, &[-0.1]),
        Err(RbfError::BadSmoothing { index: 0 })
    ));
}

/// The interpolant at its own centres from the system's diagonal alone is the interpolant
/// evaluated there, for every kernel (the multiquadric's LU included), smoothed and exact.
#[test]
fn values_at_the_centres_need_no_kernel_evaluated() {
    let centres = cloud(60, 7);
    let values: Vec<DVec3> = centres.iter().map(|p| field(*p)).collect();
    let smoothing: Vec<f64> = (0..60).map(|i| 0.05 * (i % 5) as f64).collect();
    for name in KERNEL_NAMES {
        let kernel = Kernel::named(name, 0.6).expect("kernel");
        for l in [&[][..], &smoothing[..]] {
            let system = RbfSystem::smoothing(&centres, kernel, true, l).expect("system");
            let rbf = system.solve(&values).expect("solve");
            let at = system.at_centres(&values).expect("at centres");
            for (c, a) in centres.iter().zip(&at) {
                let want = rbf.at(*c);
                assert!(
                    (want - *a).length() < 1e-9 * (1.0 + want.length()),
                    "{name}, smoothing {}: {a} where the interpolant is {want}",
                    !l.is_empty()
                );
            }
        }
    }
}
