use baselines::fuzzy::*;
fn main() {
    for (name, e) in [
        ("maxmin cog", MamdaniEngine::paper_default()),
        ("summin cog", MamdaniEngine::paper_default().with_aggregation(Aggregation::SumMin)),
        ("maxmin coa", MamdaniEngine::paper_default().with_defuzzifier(Defuzzifier::CenterOfArea)),
    ] {
        for n in [61, 121, 241] {
            let l = LookupSurface::build(&e, n, n).unwrap();
            println!("{name} n={n} 601={:.5} 997={:.5} 2003={:.5}", l.max_deviation(&e, 601), l.max_deviation(&e, 997), l.max_deviation(&e, 2003));
        }
    }
}
