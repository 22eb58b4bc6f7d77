//! Every shader variant that the ops and the completer's texture ends can request parses and
//! validates with naga. Needs no GPU.

use dcirnet::shader::{shader_names, KernelKey};

/// The ops' variants and those of the texture ends, which run outside the graph.
fn all_variants() -> Vec<KernelKey> {
    let mut v = dcirnet::ops::all_variants();
    v.extend(dcirnet::completer::texture_io::variants());
    v
}

#[test]
fn every_variant_validates_with_naga() {
    let variants = all_variants();
    assert!(
        variants.len() > 10,
        "expected the op families to list their variants"
    );
    let mut failures = Vec::new();
    for key in &variants {
        if let Err(e) = key.validate() {
            failures.push(format!("{key}:\n{e}"));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} variants fail:\n{}",
        failures.len(),
        variants.len(),
        failures.join("\n")
    );
}

#[test]
fn every_shader_file_is_used_by_some_variant() {
    let variants = all_variants();
    for name in shader_names() {
        assert!(
            variants.iter().any(|k| k.shader == name),
            "shaders/{name}.wgsl is never validated"
        );
    }
}

#[test]
fn a_broken_variant_is_reported_with_its_name() {
    let key = KernelKey::new("no_such_shader", Default::default());
    assert!(key.validate().unwrap_err().contains("no_such_shader"));
}
