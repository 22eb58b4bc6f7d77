//! Weight files: the committed tiny weights match the configuration's schema; a file that does
//! not is refused with every missing, unexpected and mis-shaped tensor named.

mod common;

use dcirnet::model::{schema, DcirConfig, WeightStore};
use std::collections::BTreeMap;
use std::path::Path;

#[test]
fn golden_weights_match_the_tiny_schema() {
    let store = common::golden::weights();
    let cfg = store.config().unwrap();
    assert_eq!(cfg, DcirConfig::tiny());
    store
        .check(&schema::model(&cfg), &schema::is_ignored_buffer)
        .unwrap();
}

#[test]
fn mismatches_are_all_listed() {
    let cfg = DcirConfig::tiny();
    let mut tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)> = schema::model(&cfg)
        .into_iter()
        .map(|(n, s)| {
            let len = s.iter().product();
            (n, (s, vec![0.0; len]))
        })
        .collect();
    tensors.remove("fusion_2.mix_rgb.conv.weight");
    tensors.insert(
        "decode_head_confidence.conv_seg.weight".into(),
        (vec![2, 64, 1, 1], vec![0.0; 128]),
    );
    tensors.insert(
        "refine.neck_fuse.conv.weight".into(),
        (vec![16, 20, 3, 3], vec![0.0; 16 * 20 * 9]),
    );
    let mut meta = BTreeMap::new();
    meta.insert("format".to_string(), "dcirnet/1".to_string());
    meta.insert("dcirnet.config".to_string(), cfg.to_json());
    let store = WeightStore::from_tensors(&tensors, meta, Path::new("broken.safetensors")).unwrap();
    let err = store
        .check(
            &schema::model(&store.config().unwrap()),
            &schema::is_ignored_buffer,
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("broken.safetensors"), "{err}");
    assert!(
        err.contains("1 missing [fusion_2.mix_rgb.conv.weight]"),
        "{err}"
    );
    assert!(
        err.contains("1 unexpected [decode_head_confidence.conv_seg.weight]"),
        "{err}"
    );
    assert!(
        err.contains("refine.neck_fuse.conv.weight: [16, 20, 3, 3], expected [16, 21, 3, 3]"),
        "{err}"
    );
}

#[test]
fn a_file_without_dcirnet_metadata_is_refused() {
    let mut tensors = BTreeMap::new();
    tensors.insert("x".to_string(), (vec![1], vec![0.0f32]));
    let store =
        WeightStore::from_tensors(&tensors, BTreeMap::new(), Path::new("plain.safetensors"))
            .unwrap();
    let err = store.config().unwrap_err().to_string();
    assert!(
        err.contains("plain.safetensors") && err.contains("format"),
        "{err}"
    );
    let err = WeightStore::from_bytes(b"not a safetensors file".to_vec(), Path::new("junk.bin"))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("junk.bin"), "{err}");
}

#[test]
fn the_training_size_is_read_from_the_metadata() {
    let net = dcirnet::DcirNet::open(&common::bundled_weights()).unwrap();
    assert_eq!(net.default_net_size(), Some((240, 320)));
    // The test weights do not say: the completer's default is then the frame's size.
    let store = common::golden::weights();
    assert_eq!(store.net_size().unwrap(), None);
    let tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)> = store
        .names()
        .map(|n| (n.to_string(), store.get_any(n).unwrap()))
        .collect();
    let with_size = |size: &str| {
        let mut meta = BTreeMap::new();
        meta.insert("format".to_string(), "dcirnet/1".to_string());
        meta.insert("dcirnet.config".to_string(), DcirConfig::tiny().to_json());
        meta.insert("dcirnet.net_size".to_string(), size.to_string());
        WeightStore::from_tensors(&tensors, meta, Path::new("sized.safetensors")).unwrap()
    };
    let net = dcirnet::DcirNet::from_store(with_size(r#"{"height":126,"width":224}"#)).unwrap();
    assert_eq!(net.default_net_size(), Some((126, 224)));
    for bad in [
        r#"{"height":0,"width":224}"#,
        r#"{"height":100000,"width":224}"#,
        r#"[240,320]"#,
        r#"{"height":240}"#,
    ] {
        let err = dcirnet::DcirNet::from_store(with_size(bad))
            .err()
            .unwrap_or_else(|| panic!("{bad} accepted"))
            .to_string();
        assert!(
            err.contains("sized.safetensors") && err.contains("'dcirnet.net_size' metadata"),
            "{err}"
        );
    }
}
