//! Tests of the Mamdani engine ([`super`]).

use super::*;
use crate::fuzzy::{MembershipFunction, Shoulder, Term, SEVEN_TERM_NAMES};

const EPS: f64 = 1e-12;

fn engines() -> Vec<(&'static str, MamdaniEngine)> {
    let base = MamdaniEngine::paper_default();
    vec![
        ("max-min/centroid", base.clone()),
        ("max-min/coa", base.clone().with_defuzzifier(Defuzzifier::CenterOfArea)),
        ("sum-min/centroid", base.clone().with_aggregation(Aggregation::SumMin)),
        (
            "sum-min/coa/product",
            base.with_aggregation(Aggregation::SumMin)
                .with_defuzzifier(Defuzzifier::CenterOfArea)
                .with_and_op(And::Product),
        ),
    ]
}

fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n).map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64).collect()
}

#[test]
fn paper_universe_is_the_13_levels() {
    let e = MamdaniEngine::paper_default();
    let levels = [-1.0, -0.83, -0.66, -0.5, -0.33, -0.16, 0.0, 0.16, 0.33, 0.5, 0.66, 0.83, 1.0];
    assert_eq!(e.output_points(), 13);
    for (u, l) in e.universe().iter().zip(levels) {
        assert!((u - l).abs() < 0.01, "{u} vs {l}");
    }
    assert_eq!(e.universe()[6], 0.0);
    assert_eq!(e.universe()[0], -1.0);
    assert_eq!(e.universe()[12], 1.0);
}

/// Hand computation at (x, y) = (0.5, −0.1) on the paper engine.
///
/// Fuzzification (terms 1/3 apart): x = 0.5 is halfway between PS (1/3) and PM (2/3):
/// μ_PS = μ_PM = 0.5; y = −0.1: μ_Z = 1 − 0.1·3 = 0.7, μ_NS = 0.3.
/// Rules (out = clamp(9 − i − j)): (PS, NS) → Z, (PS, Z) → NS, (PM, NS) → NS, (PM, Z) → NM,
/// strengths min: 0.3, 0.5, 0.3, 0.5. Max per output term: W_Z = 0.3, W_NS = 0.5, W_NM = 0.5.
/// Output terms on the 13 points u_p = (p − 6)/6: NM = {p1: ½, p2: 1, p3: ½},
/// NS = {p3: ½, p4: 1, p5: ½}, Z = {p5: ½, p6: 1, p7: ½}.
/// Max-min aggregate: p1..p5 = 0.5, p6 = p7 = 0.3 (p3: max(½, ½); p5: max(½, 0.3)).
/// Centroid: Σμ = 5·0.5 + 2·0.3 = 3.1; Σuμ = 0.5·(−5 −4 −3 −2 −1)/6 + 0.3·(0 + 1)/6
/// = −1.25 + 0.05 = −1.2; u* = −1.2/3.1 = −12/31 ≈ −0.3871.
#[test]
fn hand_computed_max_min_centroid() {
    let e = MamdaniEngine::paper_default();
    let fired = e.fired_rules(0.5, -0.1);
    let got: Vec<(usize, usize, usize)> = fired.iter().map(|r| (r.x_term, r.y_term, r.output_term)).collect();
    assert_eq!(got, vec![(4, 2, 3), (4, 3, 2), (5, 2, 2), (5, 3, 1)]);
    let strengths: Vec<f64> = fired.iter().map(|r| r.strength).collect();
    for (s, want) in strengths.iter().zip([0.3, 0.5, 0.3, 0.5]) {
        assert!((s - want).abs() < EPS, "{strengths:?}");
    }
    let agg = e.aggregated(0.5, -0.1);
    let want = [0.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0];
    for (a, w) in agg.iter().zip(want) {
        assert!((a - w).abs() < EPS, "{agg:?}");
    }
    assert!((e.infer(0.5, -0.1) - (-12.0 / 31.0)).abs() < EPS);
}

/// Same point with sum-min: each rule adds its clipped set.
/// p1 = p2 = 0.5 (NM); p3 = 0.5 (NM) + 0.5 (NS, w 0.5) + 0.3 (NS, w 0.3) = 1.3;
/// p4 = 0.5 + 0.3 = 0.8; p5 = 0.5 + 0.3 (NS) + 0.3 (Z) = 1.1; p6 = p7 = 0.3.
/// Σμ = 4.8; Σuμ = (−2.5 − 2 − 3.9 − 1.6 − 1.1 + 0 + 0.3)/6 = −1.8; u* = −1.8/4.8 = −3/8.
/// (The aggregate exceeds 1 at p3 and p5: sum-min is not clipped.)
#[test]
fn hand_computed_sum_min_centroid() {
    let e = MamdaniEngine::paper_default().with_aggregation(Aggregation::SumMin);
    let agg = e.aggregated(0.5, -0.1);
    let want = [0.0, 0.5, 0.5, 1.3, 0.8, 1.1, 0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0];
    for (a, w) in agg.iter().zip(want) {
        assert!((a - w).abs() < EPS, "{agg:?}");
    }
    assert!((e.infer(0.5, -0.1) - (-0.375)).abs() < EPS);
}

/// Product AND at the same point: strengths 0.15 (Z), 0.35 (NS), 0.15 (NS), 0.35 (NM);
/// max-min aggregate p1..p5 = 0.35, p6 = p7 = 0.15; Σμ = 2.05,
/// Σuμ = 0.35·(−15/6) + 0.15·(1/6) = −0.85; u* = −0.85/2.05 = −17/41.
#[test]
fn hand_computed_product_and() {
    let e = MamdaniEngine::paper_default().with_and_op(And::Product);
    assert!((e.infer(0.5, -0.1) - (-17.0 / 41.0)).abs() < EPS);
}

#[test]
fn a_single_fired_term_defuzzifies_to_its_peak() {
    // x = 0 is Z only, y = −1/3 is NS only: one rule (Z, NS) → PS fires with strength 1.
    for (name, e) in engines() {
        let fired = e.fired_rules(0.0, -1.0 / 3.0);
        assert_eq!(fired.len(), 1, "{name}");
        assert_eq!(SEVEN_TERM_NAMES[fired[0].output_term], "PS");
        assert!((e.infer(0.0, -1.0 / 3.0) - 1.0 / 3.0).abs() < EPS, "{name}");
    }
    // The paper's rules: (PS, NS) → Z gives exactly 0; (NB, NB) → PB gives the centroid of
    // PB cut by the universe, (1·1 + ½·5/6)/(1 + ½) = 17/18.
    let e = MamdaniEngine::paper_default();
    assert_eq!(e.infer(1.0 / 3.0, -1.0 / 3.0), 0.0);
    assert!((e.infer(-1.0, -1.0) - 17.0 / 18.0).abs() < EPS);
    assert!((e.infer(-7.0, -3.0) - 17.0 / 18.0).abs() < EPS); // shoulders saturate
    assert_eq!(e.infer(0.0, 0.0), 0.0);
}

#[test]
fn no_firing_gives_zero_and_nan_gives_nan() {
    // Three plain triangles (no shoulders): nothing fires outside [−2, 2].
    let v = LinguisticVariable::evenly_spaced("x", &["N", "Z", "P"], -1.0, 1.0, false).unwrap();
    let rules = RuleTable::anti_diagonal(3).unwrap();
    let e = MamdaniEngine::new(v.clone(), v.clone(), v, rules).unwrap();
    assert!(e.fired_rules(5.0, 0.0).is_empty());
    assert_eq!(e.infer(5.0, 0.0), 0.0);
    assert!(e.aggregated(5.0, 0.0).iter().all(|&m| m == 0.0));
    let sum = e.clone().with_aggregation(Aggregation::SumMin);
    assert_eq!(sum.infer(0.0, -3.0), 0.0);
    assert!(e.infer(f64::NAN, 0.0).is_nan());
    assert!(e.infer(0.0, f64::NAN).is_nan());
    // Infinite inputs are fine (shoulders saturate).
    let p = MamdaniEngine::paper_default();
    assert_eq!(p.infer(f64::INFINITY, f64::NEG_INFINITY), 0.0);
}

#[test]
fn engine_is_odd_symmetric() {
    let grid = linspace(-1.5, 1.5, 121);
    for (name, e) in engines() {
        for &x in &grid {
            for &y in &grid {
                let (a, b) = (e.infer(x, y), e.infer(-x, -y));
                if e.aggregation() == Aggregation::MaxMin {
                    assert_eq!(a, -b, "{name} at ({x}, {y})");
                } else {
                    assert!((a + b).abs() < EPS, "{name} at ({x}, {y}): {a} {b}");
                }
            }
        }
        assert_eq!(e.infer(0.0, 0.0), 0.0, "{name}");
    }
}

#[test]
fn default_surface_decreases_along_the_diagonal() {
    for (name, e) in engines() {
        let ts = linspace(-2.0 / 3.0, 2.0 / 3.0, 801);
        let us: Vec<f64> = ts.iter().map(|&t| e.infer(t, t)).collect();
        for (k, w) in us.windows(2).enumerate() {
            assert!(w[1] <= w[0] + EPS, "{name}: rises at t = {}: {} → {}", ts[k], w[0], w[1]);
        }
        assert!(us[0] > 0.9 && us[800] < -0.9, "{name}");
        // Saturated corners: every fired rule concludes PB; the output stays in a band.
        let lo = if e.defuzzifier() == Defuzzifier::Centroid { 11.0 / 12.0 } else { 0.87 };
        for t in linspace(-3.0, -2.0 / 3.0, 301) {
            let u = e.infer(t, t);
            assert!((lo - EPS..=17.0 / 18.0 + EPS).contains(&u), "{name}: u({t}) = {u}");
        }
    }
}

#[test]
fn surface_is_bounded_by_the_outer_peaks() {
    let e = MamdaniEngine::paper_default();
    let xs = linspace(-2.0, 2.0, 81);
    for u in control_surface(&e, &xs, &xs) {
        assert!(u.abs() <= 17.0 / 18.0 + EPS);
    }
}

#[test]
fn control_surface_is_row_major_over_x() {
    let e = MamdaniEngine::paper_default();
    let xs = [-0.5, 0.0, 0.25];
    let ys = [0.1, 0.7];
    let s = control_surface(&e, &xs, &ys);
    assert_eq!(s.len(), 6);
    for (i, &x) in xs.iter().enumerate() {
        for (j, &y) in ys.iter().enumerate() {
            assert_eq!(s[i * ys.len() + j], e.infer(x, y));
        }
    }
}

#[test]
fn finer_output_universe_changes_the_surface_little() {
    let e13 = MamdaniEngine::paper_default();
    let e257 = MamdaniEngine::paper_default().with_output_points(257).unwrap();
    assert_eq!(e257.universe().len(), 257);
    let grid = linspace(-1.0, 1.0, 41);
    let mut worst = 0.0f64;
    for &x in &grid {
        for &y in &grid {
            worst = worst.max((e13.infer(x, y) - e257.infer(x, y)).abs());
            assert_eq!(e257.infer(x, y), -e257.infer(-x, -y));
        }
    }
    assert!(worst < 0.1, "{worst}");
}

#[test]
fn gaussian_and_trapezoid_terms_work() {
    let g = |m: f64| MembershipFunction::gaussian(m, 0.4).unwrap();
    let terms = |v: [MembershipFunction; 3]| {
        ["N", "Z", "P"].iter().zip(v).map(|(n, mf)| Term { name: n.to_string(), mf }).collect()
    };
    let x = LinguisticVariable::new("x", -1.0, 1.0, terms([g(-1.0), g(0.0), g(1.0)])).unwrap();
    let trap = [
        MembershipFunction::trapezoid(-2.0, -1.5, -1.0, 0.0).unwrap(),
        MembershipFunction::triangle(-1.0, 0.0, 1.0).unwrap(),
        MembershipFunction::triangle_with_shoulder(0.0, 1.0, 2.0, Shoulder::Right).unwrap(),
    ];
    let u = LinguisticVariable::new("u", -1.0, 1.0, terms(trap)).unwrap();
    let e = MamdaniEngine::new(x.clone(), x, u, RuleTable::anti_diagonal(3).unwrap()).unwrap();
    // Gaussians fire all nine rules everywhere.
    assert_eq!(e.fired_rules(0.2, -0.4).len(), 9);
    let v = e.infer(0.3, 0.2);
    assert!(v < 0.0 && v > -1.0, "{v}");
}

#[test]
fn validation_errors_name_the_field() {
    let v7 = LinguisticVariable::seven_terms(-1.0, 1.0).unwrap();
    let out7 = LinguisticVariable::seven_terms_output(-1.0, 1.0).unwrap();
    let v3 = LinguisticVariable::evenly_spaced("x", &["N", "Z", "P"], -1.0, 1.0, true).unwrap();
    let err = MamdaniEngine::new(v3.clone(), v7.clone(), out7.clone(), RuleTable::paper_default());
    assert_eq!(err.unwrap_err().field, "rules");
    let err = MamdaniEngine::new(v7.clone(), v7.clone(), v3.clone(), RuleTable::paper_default());
    assert_eq!(err.unwrap_err().field, "rules[0][0]");
    let e = MamdaniEngine::paper_default();
    assert_eq!(e.clone().with_output_points(1).unwrap_err().field, "output_points");
    assert_eq!(e.with_output_points(MAX_OUTPUT_POINTS + 1).unwrap_err().field, "output_points");
    // An output term narrower than the output grid spacing never shows on the universe.
    let narrow = Term { name: "T".into(), mf: MembershipFunction::triangle(0.05, 0.08, 0.1).unwrap() };
    let wide = Term { name: "W".into(), mf: MembershipFunction::triangle(-1.0, 0.0, 1.0).unwrap() };
    let out = LinguisticVariable::new("u", -1.0, 1.0, vec![wide, narrow]).unwrap();
    let rules = RuleTable::new(vec![vec![0, 1, 0], vec![0, 1, 0], vec![0, 1, 0]]).unwrap();
    let err = MamdaniEngine::new(v3.clone(), v3.clone(), out.clone(), rules.clone());
    assert_eq!(err.unwrap_err().field, "output.terms[1]");
    // …but it does on a fine enough one (via JSON, which discretizes once).
    let mut json = serde_json::to_value(MamdaniEngine::paper_default()).unwrap();
    json["output"] = serde_json::to_value(&out).unwrap();
    json["input_x"] = serde_json::to_value(&v3).unwrap();
    json["input_y"] = serde_json::to_value(&v3).unwrap();
    json["rules"] = serde_json::to_value(rules.to_rows()).unwrap();
    json["output_points"] = 201.into();
    let e: MamdaniEngine = serde_json::from_value(json).unwrap();
    assert_eq!(e.output_points(), 201);
}

#[test]
fn json_round_trip_and_validated_loading() {
    let e = MamdaniEngine::paper_default().with_aggregation(Aggregation::SumMin);
    let json = serde_json::to_string_pretty(&e).unwrap();
    assert!(json.contains("\"PB\"") && json.contains("\"sum_min\""), "{json}");
    let back: MamdaniEngine = serde_json::from_str(&json).unwrap();
    assert_eq!(back, e);
    assert_eq!(back.infer(0.3, -0.55), e.infer(0.3, -0.55));

    // Index cells and omitted options (defaults) are accepted.
    let mut v = serde_json::to_value(MamdaniEngine::paper_default()).unwrap();
    v["rules"] = serde_json::to_value(RuleTable::paper_default().to_rows()).unwrap();
    for k in ["and_op", "aggregation", "defuzzifier", "output_points"] {
        v.as_object_mut().unwrap().remove(k);
    }
    let loaded: MamdaniEngine = serde_json::from_value(v.clone()).unwrap();
    assert_eq!(loaded, MamdaniEngine::paper_default());

    // Errors carry the full field path.
    let mut bad = v.clone();
    bad["rules"][0][1] = "XL".into();
    let err = serde_json::from_value::<MamdaniEngine>(bad).unwrap_err().to_string();
    assert!(err.contains("`rules[0][1]`"), "{err}");
    let mut bad = v.clone();
    bad["input_y"]["terms"][2]["mf"]["c"] = (-5.0).into();
    let err = serde_json::from_value::<MamdaniEngine>(bad).unwrap_err().to_string();
    assert!(err.contains("`input_y.terms[2].mf.c`"), "{err}");
    let mut bad = v;
    bad["defuzzifier"] = "mean_of_maxima".into();
    assert!(serde_json::from_value::<MamdaniEngine>(bad).is_err());
}

#[test]
fn display_shows_variables_and_the_rule_grid() {
    let s = MamdaniEngine::paper_default().to_string();
    assert!(s.contains("rules (49):"), "{s}");
    assert!(s.contains("x\\y | NB NM NS  Z PS PM PB"), "{s}");
    assert!(s.contains("NB: left_shoulder"), "{s}");
}

#[test]
fn infer_does_not_allocate() {
    let engines = engines();
    let grid = linspace(-1.2, 1.2, 37);
    let mut acc = 0.0;
    // allocation-counter counts the allocations of this thread only.
    let counted = allocation_counter::measure(|| {
        for (_, e) in &engines {
            for &x in &grid {
                for &y in &grid {
                    acc += e.infer(x, y);
                }
            }
        }
    });
    assert_eq!(counted.count_total, 0, "infer allocated");
    assert!(acc.is_finite());
}

/// Engines on which `infer` takes the max-min / centroid kernel: the paper's, 5 and 9 terms,
/// other universes, other output resolutions, inputs without shoulders, narrower input supports,
/// a scrambled rule table, different x and y variables.
fn kernel_engines() -> Vec<(String, MamdaniEngine)> {
    let names = |n: usize| (0..n).map(|k| format!("T{k}")).collect::<Vec<_>>();
    let even = |n: usize, lo: f64, hi: f64, shoulders: bool| {
        let names = names(n);
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        LinguisticVariable::evenly_spaced("v", &names, lo, hi, shoulders).unwrap()
    };
    let engine = |x: LinguisticVariable, y: LinguisticVariable, u: LinguisticVariable, rules: RuleTable| {
        MamdaniEngine::new(x.with_name("x"), y.with_name("y"), u.with_name("u"), rules).unwrap()
    };
    let mut out = vec![("paper".to_string(), MamdaniEngine::paper_default())];
    for n in [3, 5, 9] {
        let rules = RuleTable::anti_diagonal(n).unwrap();
        out.push((
            format!("{n} terms"),
            engine(even(n, -1.0, 1.0, true), even(n, -1.0, 1.0, true), even(n, -1.0, 1.0, false), rules),
        ));
    }
    let rules = RuleTable::paper_default();
    out.push((
        "other universes".into(),
        engine(even(7, -2.0, 3.0, true), even(7, -0.5, 0.25, true), even(7, -0.3, 1.7, false), rules.clone()),
    ));
    out.push((
        "no shoulders".into(),
        engine(
            even(7, -1.0, 1.0, false),
            even(7, -1.0, 1.0, false),
            even(7, -1.0, 1.0, false),
            rules.clone(),
        ),
    ));
    for points in [7, 19, 25, 31] {
        out.push((
            format!("{points} points"),
            MamdaniEngine::paper_default().with_output_points(points).unwrap(),
        ));
    }
    // Narrower input supports (still a ladder) and a scrambled table.
    let narrow = LinguisticVariable::new(
        "v",
        -1.0,
        1.0,
        (0..5)
            .map(|k| {
                let b = -1.0 + 0.5 * k as f64;
                let (a, c) = (if k == 0 { b - 0.5 } else { b - 0.3 }, if k == 4 { b + 0.5 } else { b + 0.4 });
                Term { name: format!("N{k}"), mf: MembershipFunction::triangle(a, b, c).unwrap() }
            })
            .collect(),
    )
    .unwrap();
    let scrambled =
        RuleTable::new((0..5).map(|i| (0..5).map(|j| (3 * i + 5 * j + 1) % 5).collect()).collect()).unwrap();
    out.push((
        "narrow, scrambled".into(),
        engine(narrow.clone(), even(5, 0.0, 2.0, true), even(5, -1.0, 1.0, false), scrambled),
    ));
    let rect = RuleTable::new((0..5).map(|i| (0..3).map(|j| (i + j) % 5).collect()).collect()).unwrap();
    out.push(("5 × 3".into(), engine(narrow, even(3, -1.0, 1.0, true), even(5, -1.0, 1.0, false), rect)));
    out
}

/// Inputs at and beside every breakpoint of `v`, at ±0, ±∞, huge and NaN.
fn edge_inputs(v: &LinguisticVariable) -> Vec<f64> {
    let mut xs =
        vec![0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN, f64::NAN, 1e-300, -1e-300];
    for term in v.terms() {
        if let MembershipFunction::Triangle { a, b, c, .. } = term.mf {
            xs.extend(
                [a, b, c, 0.5 * (a + b), 0.5 * (b + c)].iter().flat_map(|&p| [p, p.next_down(), p.next_up()]),
            );
        }
    }
    xs
}

#[test]
fn the_kernel_is_chosen_exactly_for_its_configuration() {
    for (name, e) in kernel_engines() {
        assert!(e.kernel.is_some(), "{name}");
    }
    let base = MamdaniEngine::paper_default();
    assert!(base.clone().with_and_op(And::Product).kernel.is_none());
    assert!(base.clone().with_aggregation(Aggregation::SumMin).kernel.is_none());
    assert!(base.clone().with_defuzzifier(Defuzzifier::CenterOfArea).kernel.is_none());
    assert!(base.clone().with_output_points(33).unwrap().kernel.is_none());
    // Back to the kernel's configuration: re-derived.
    let back = base.clone().with_aggregation(Aggregation::SumMin).with_aggregation(Aggregation::MaxMin);
    assert_eq!(back, base);
    assert!(back.kernel.is_some());
    // Through JSON too.
    let loaded: MamdaniEngine = serde_json::from_str(&serde_json::to_string(&base).unwrap()).unwrap();
    assert!(loaded.kernel.is_some());
    // Gaussian inputs are no ladder.
    let g = |m: f64| MembershipFunction::gaussian(m, 0.4).unwrap();
    let terms =
        ["N", "Z", "P"].iter().zip([g(-1.0), g(0.0), g(1.0)]).map(|(n, mf)| Term { name: n.to_string(), mf });
    let gx = LinguisticVariable::new("x", -1.0, 1.0, terms.collect()).unwrap();
    let v3 = LinguisticVariable::evenly_spaced("u", &["N", "Z", "P"], -1.0, 1.0, false).unwrap();
    let e = MamdaniEngine::new(gx, v3.clone(), v3, RuleTable::anti_diagonal(3).unwrap()).unwrap();
    assert!(e.kernel.is_none());
}

#[test]
fn the_kernel_gives_the_general_bits_at_the_edges() {
    for (name, e) in kernel_engines() {
        let (xs, ys) = (edge_inputs(e.input_x()), edge_inputs(e.input_y()));
        for &x in &xs {
            for &y in &ys {
                let (fast, general) = (e.infer(x, y), e.infer_general(x, y));
                assert_eq!(
                    fast.to_bits(),
                    general.to_bits(),
                    "{name} at ({x:e}, {y:e}): {fast} vs {general}"
                );
            }
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(20_000))]

    /// Random inputs over and beyond the universes (and exactly on the breakpoints) on every
    /// kernel engine.
    #[test]
    fn the_kernel_gives_the_general_bits(
        engine in proptest::sample::select(kernel_engines()),
        x in -4.0..4.0f64,
        y in -4.0..4.0f64,
        snap in proptest::prelude::any::<(bool, bool, proptest::sample::Index, proptest::sample::Index)>(),
    ) {
        let (name, e) = engine;
        let (edge_x, edge_y) = (edge_inputs(e.input_x()), edge_inputs(e.input_y()));
        let x = if snap.0 { *snap.2.get(&edge_x) } else { x };
        let y = if snap.1 { *snap.3.get(&edge_y) } else { y };
        let (fast, general) = (e.infer(x, y), e.infer_general(x, y));
        proptest::prop_assert_eq!(fast.to_bits(), general.to_bits(), "{} at ({:e}, {:e})", name, x, y);
    }
}
