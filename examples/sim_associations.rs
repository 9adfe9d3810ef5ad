//! How often the simulated campus's data association goes wrong, per seed: over the held-out
//! weeks, the share of the localiser's matches (its noisy pose, its gate) and of the
//! associations the same rule makes with the true pose against the full prior map whose
//! landmark is not the detection's true source, split by the landmark's kind; and how often
//! a stale landmark captured a new object's detection in the training weeks' matches.
//!
//!     cargo run --release --example sim_associations -- [--gate M] SEED...
//!
//! The figures the studies of the evaluation's own data association start from.

use map_scorer::sim::{AssociationTruth, SimConfig, Simulation, DEFAULT_HELDOUT, DEFAULT_WEEKS};

fn line(label: &str, t: &AssociationTruth) -> String {
    let share = |n: usize| n as f64 / t.wrong().max(1) as f64;
    format!(
        "{label:<22} {:>7} matches, {:>5} wrong ({:.2}%): static {:.0}%, transient {:.0}%, \
         removed {:.0}%; {:.0}% of them an unmapped object's or clutter's",
        t.matches,
        t.wrong(),
        100.0 * t.wrong_rate(),
        100.0 * share(t.wrong_static),
        100.0 * share(t.wrong_transient),
        100.0 * share(t.wrong_removed),
        100.0 * share(t.captured_unmapped),
    )
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut gate = None;
    if let Some(i) = args.iter().position(|a| a == "--gate") {
        gate = Some(args[i + 1].parse::<f64>().expect("--gate M"));
        args.drain(i..i + 2);
    }
    let seeds: Vec<u64> = if args.is_empty() {
        vec![1, 2, 3, 4, 5, 7]
    } else {
        args.iter().map(|a| a.parse().expect("a seed")).collect()
    };
    for seed in seeds {
        let config = SimConfig::new(seed, DEFAULT_WEEKS, DEFAULT_HELDOUT).unwrap();
        let sim = Simulation::new(config);
        let gate = gate.unwrap_or(sim.config.drive.gate_m);
        let mut localiser = AssociationTruth::default();
        let (mut truth, mut training) = (localiser, localiser);
        for week in sim.config.heldout_weeks() {
            let w = sim.week(week);
            localiser = localiser + sim.association_truth(&w.matches);
            truth = truth + sim.association_truth(&sim.associate_with_truth(&w.log, gate));
        }
        for week in sim.config.training_weeks() {
            training = training + sim.association_truth(&sim.week(week).matches);
        }
        println!("seed {seed} (gate {gate} m for the true pose)");
        println!("  {}", line("held-out, localiser", &localiser));
        println!("  {}", line("held-out, true pose", &truth));
        println!("  {}", line("training, localiser", &training));
    }
}
