//! The kernels the test suite uses compile and run on the test adapter (naga's validation in
//! `tests/shaders.rs` does not reach the driver's own compiler), compiled ahead on every core.
//!
//! lavapipe compiles a pipeline at its first dispatch, one at a time, and a cold test phase on a
//! 2-core machine spent most of its time there. [`GpuContext::precompile`] compiles the list in
//! `tests/golden/test-kernels.txt` (the pipelines the suite built when `bash
//! xtask/test-kernels.sh` last ran) on both cores and leaves the machine code in Mesa's disk
//! cache. Cargo runs test binaries in name order, so this one comes first and every later
//! binary finds its kernels compiled. A kernel missing from the list still works: it compiles
//! at its first dispatch, as before.
//!
//! [`GpuContext::precompile`]: dcirnet::GpuContext::precompile

mod common;

use dcirnet::context::{compiles_once, pipeline_line, BindingSignature};
use dcirnet::shader::KernelKey;
use dcirnet::KernelProfile;
use std::collections::HashMap;

const LIST: &str = include_str!("golden/test-kernels.txt");

/// Every pipeline the ops and the texture ends can build, by its line in the list.
fn variants_by_line() -> HashMap<String, (KernelKey, BindingSignature)> {
    dcirnet::ops::all_variants()
        .into_iter()
        .chain(dcirnet::completer::texture_io::variants())
        .map(|v| {
            let line = pipeline_line(&v.key, &v.interface.bindings);
            (line, (v.key, v.interface.bindings))
        })
        .collect()
}

fn listed() -> impl Iterator<Item = &'static str> {
    LIST.lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
}

#[test]
fn every_listed_kernel_is_a_variant_of_the_ops() {
    let variants = variants_by_line();
    let unknown: Vec<&str> = listed().filter(|l| !variants.contains_key(*l)).collect();
    assert!(
        unknown.is_empty(),
        "tests/golden/test-kernels.txt lists pipelines no op builds (run bash \
         xtask/test-kernels.sh):\n{}",
        unknown.join("\n")
    );
    assert!(listed().count() > 40, "the list is nearly empty");
}

#[test]
fn the_kernels_the_tests_use_compile_on_the_adapter() {
    let variants = variants_by_line();
    // The texture ends bind the host's textures, which a one-workgroup compile cannot fake:
    // their own tests compile them.
    let kernels: Vec<(KernelKey, BindingSignature)> = listed()
        .filter_map(|l| variants.get(l).cloned())
        .filter(|(_, s)| compiles_once(s))
        .collect();
    let ctx = common::ctx(KernelProfile::Cpu);
    let start = std::time::Instant::now();
    let compiled = ctx
        .precompile(&kernels, |c| {
            eprintln!("{:>7.2} s  {}", c.elapsed.as_secs_f64(), c.kernel)
        })
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "{} kernels in {:.1} s",
        compiled.len(),
        start.elapsed().as_secs_f64()
    );
    let mut names: Vec<String> = compiled.into_iter().map(|c| c.kernel).collect();
    let mut expected: Vec<String> = kernels.iter().map(|(k, _)| k.to_string()).collect();
    names.sort();
    expected.sort();
    assert_eq!(names, expected);
}
