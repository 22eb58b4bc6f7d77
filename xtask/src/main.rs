//! Developer tasks: `cargo xtask <task>`.
//!
//! - `bench gemm [--profile cpu|gpu|both] [--min-seconds S]`: GEMM GFLOP/s on the Swin-T shapes
//!   and 1024³ for each kernel profile, next to a CPU sgemm (matrixmultiply) in the same run.
//! - `bench conv [--profile cpu|gpu|both] [--min-seconds S] [--quick]`: implicit-GEMM conv
//!   GFLOP/s on the decoder and refinement shapes, next to plain GEMMs of the same size.

mod bench_conv;
mod bench_gemm;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("bench") => match args.get(1).map(String::as_str) {
            Some("gemm") => bench_gemm::run(&args[2..]),
            Some("conv") => bench_conv::run(&args[2..]),
            other => Err(format!(
                "unknown benchmark {other:?}; available: gemm, conv"
            )),
        },
        _ => Err(
            "usage: cargo xtask bench gemm|conv [--profile cpu|gpu|both] [--min-seconds S]"
                .to_string(),
        ),
    };
    if let Err(e) = result {
        eprintln!("xtask: {e}");
        std::process::exit(2);
    }
}

/// The value after `--name`, if present.
pub fn flag<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}
