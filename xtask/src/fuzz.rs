//! `cargo xtask fuzz LOADER|all [--seconds N] [--seed S] [--max-allocation-mib M]
//! [--max-peak-mib P]`: the mutation fuzzer of `tests/fuzz_loaders.rs` (the same
//! `dcirnet::testing::fuzz`), run for a time instead of a number of cases. Prints per loader the
//! cases, how many were accepted and refused, the largest allocation and the memory peak; a
//! failing case is written to `fuzz-failure-LOADER.bin` and the run exits 2.

use crate::flag;
use dcirnet::testing::{fuzz, Budget, Loader};
use std::time::Duration;

pub fn run(args: &[String]) -> Result<(), String> {
    let names: Vec<&str> = Loader::ALL.iter().map(|l| l.name()).collect();
    let which = args
        .first()
        .filter(|a| !a.starts_with("--"))
        .ok_or_else(|| {
            format!(
                "usage: cargo xtask fuzz LOADER|all [--seconds N]; loaders: {}",
                names.join(", ")
            )
        })?;
    let loaders: Vec<Loader> = if which == "all" {
        Loader::ALL.to_vec()
    } else {
        vec![Loader::from_name(which)
            .ok_or_else(|| format!("unknown loader '{which}'; loaders: {}", names.join(", ")))?]
    };
    let number = |name: &str, default: u64| -> Result<u64, String> {
        flag(args, name).map_or(Ok(default), |v| {
            v.parse()
                .map_err(|_| format!("{name} {v} is not a whole number"))
        })
    };
    let seconds = number("--seconds", 60)?;
    let seed = number("--seed", 1)?;
    let max_allocation = number("--max-allocation-mib", 256)? << 20;
    let max_peak = number("--max-peak-mib", 512)? << 20;
    crate::ALLOC.set_limit(max_allocation as usize);
    println!("loader | cases | ok | errors | largest allocation | peak | slowest case | cases/s");
    println!("---|---|---|---|---|---|---|---");
    for loader in loaders {
        let budget = Budget::Time(Duration::from_secs(seconds));
        match fuzz(loader, seed, budget, Some(&crate::ALLOC), max_peak as usize) {
            Ok(s) => println!(
                "{} | {} | {} | {} | {} | {} | {:.1} ms | {:.0}",
                loader.name(),
                s.cases,
                s.ok,
                s.errors,
                bytes(s.largest_allocation),
                bytes(s.peak),
                s.slowest.as_secs_f64() * 1e3,
                s.cases as f64 / s.elapsed.as_secs_f64()
            ),
            Err(f) => {
                let file = format!("fuzz-failure-{}.bin", loader.name());
                let _ = std::fs::write(&file, &f.input);
                return Err(format!("{}: {f} (input written to {file})", loader.name()));
            }
        }
    }
    Ok(())
}

fn bytes(n: usize) -> String {
    if n >= 1 << 20 {
        format!("{:.1} MiB", n as f64 / (1 << 20) as f64)
    } else {
        format!("{:.1} KiB", n as f64 / 1024.0)
    }
}
