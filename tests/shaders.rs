//! Every shader variant that the ops and the completer's texture ends can request parses and
//! validates with naga, declares the interface its op dispatches it with, and is the only kind
//! of kernel the networks dispatch. Needs no GPU.

use dcirnet::completer::inference_graph;
use dcirnet::graph::DEFAULT_BINDING_LIMIT;
use dcirnet::model::{schema, DcirConfig, WeightStore};
use dcirnet::shader::{shader_names, KernelKey, KernelVariant};
use dcirnet::{CompleterOptions, DcirNet, KernelProfile};
use std::collections::BTreeMap;

/// The ops' variants and those of the texture ends, which run outside the graph.
fn all_variants() -> Vec<KernelVariant> {
    let mut v = dcirnet::ops::all_variants();
    v.extend(dcirnet::completer::texture_io::variants());
    v
}

/// Fails listing every variant for which `check` fails.
fn check_all(what: &str, check: impl Fn(&KernelVariant) -> Result<(), String>) {
    let variants = all_variants();
    assert!(
        variants.len() > 10,
        "expected the op families to list their variants"
    );
    let failures: Vec<String> = variants
        .iter()
        .filter_map(|v| check(v).err().map(|e| format!("{}:\n{e}", v.key)))
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {} variants {what}:\n{}",
        failures.len(),
        variants.len(),
        failures.join("\n")
    );
}

#[test]
fn every_variant_validates_with_naga() {
    check_all("fail", |v| v.key.validate().map(|_| ()));
}

#[test]
fn every_variant_declares_the_interface_of_its_wgsl() {
    check_all("differ from their WGSL", |v| {
        let wgsl = v.key.reflect()?;
        if wgsl == v.interface {
            Ok(())
        } else {
            Err(format!(
                "the op declares {:?}\nthe WGSL declares {wgsl:?}",
                v.interface
            ))
        }
    });
}

#[test]
fn every_shader_file_is_used_by_some_variant() {
    let variants = all_variants();
    for name in shader_names() {
        assert!(
            variants.iter().any(|v| v.key.shader == name),
            "shaders/{name}.wgsl is never validated"
        );
    }
}

#[test]
fn a_broken_variant_is_reported_with_its_name() {
    let key = KernelKey::new("no_such_shader", Default::default());
    assert!(key.validate().unwrap_err().contains("no_such_shader"));
    assert!(key.reflect().unwrap_err().contains("no_such_shader"));
}

/// A network of `cfg` with every weight zero: enough to build its graph.
fn zero_weights(cfg: DcirConfig) -> DcirNet {
    let store = {
        let tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)> = schema::model(&cfg)
            .into_iter()
            .map(|(name, shape)| {
                let len = shape.iter().product();
                (name, (shape, vec![0.0; len]))
            })
            .collect();
        WeightStore::from_tensors(&tensors, BTreeMap::new(), std::path::Path::new("zeros")).unwrap()
    };
    DcirNet::with_config(store, cfg).unwrap()
}

/// The tiny and the paper networks, in both profiles, at the protocol sizes and with a binding
/// limit that forces the decoder's per-level concatenation: every dispatch is of a listed
/// variant, with the parameter block and the bindings that variant declares.
#[test]
fn the_networks_dispatch_only_listed_variants_with_their_interfaces() {
    let listed: BTreeMap<KernelKey, KernelVariant> = dcirnet::ops::all_variants()
        .into_iter()
        .map(|v| (v.key.clone(), v))
        .collect();
    let mut unlisted = BTreeMap::new();
    let mut mismatched = BTreeMap::new();
    let mut dispatched = 0;
    for cfg in [DcirConfig::tiny(), DcirConfig::paper()] {
        let net = zero_weights(cfg);
        for profile in KernelProfile::ALL {
            for size in [(224, 224), (240, 320), (126, 224)] {
                for limit in [DEFAULT_BINDING_LIMIT, 1 << 20] {
                    let options = CompleterOptions::new(size.0, size.1);
                    let g = inference_graph(&net, &options, profile, size, limit).unwrap();
                    for node in g.nodes() {
                        for d in &node.dispatches {
                            dispatched += 1;
                            let Some(v) = listed.get(&d.kernel) else {
                                unlisted.insert(d.kernel.to_string(), node.label.clone());
                                continue;
                            };
                            let (size, signature) = (d.params.len() * 4, d.signature());
                            if (size, &signature)
                                != (v.interface.params_size, &v.interface.bindings)
                            {
                                mismatched.insert(
                                    d.kernel.to_string(),
                                    format!(
                                        "'{}' dispatches {size} bytes, {signature:?}; the variant \
                                         declares {:?}",
                                        node.label, v.interface
                                    ),
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(dispatched > 1000, "only {dispatched} dispatches");
    assert!(
        unlisted.is_empty(),
        "kernels dispatched but not in ops::all_variants (first node): {unlisted:#?}"
    );
    assert!(mismatched.is_empty(), "{mismatched:#?}");
}
