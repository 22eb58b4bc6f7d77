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

/// A file's tensor names and shapes, without the buffers the engine ignores.
fn stored_schema(store: &WeightStore) -> BTreeMap<String, Vec<usize>> {
    store
        .names()
        .filter(|n| !schema::is_ignored_buffer(n))
        .map(|n| (n.to_string(), store.shape(n).unwrap().to_vec()))
        .collect()
}

/// The names and shapes on disk never change. The paper configuration's schema is the committed
/// `tests/golden/paper_schema.json` (which `xtask/reference/check_reference.py` checks the
/// PyTorch reference's state dict against), its sum-mode variant the same without the residual
/// projections and with C-channel `channel_embed.0` inputs, and the tiny schema is exactly what the bundled model and the golden weights
/// (both written by the reference) hold.
#[test]
fn the_schema_is_the_names_and_shapes_on_disk() {
    let committed: BTreeMap<String, Vec<usize>> =
        serde_json::from_str(include_str!("golden/paper_schema.json")).unwrap();
    assert_eq!(committed.len(), 697);
    assert_eq!(schema::model(&DcirConfig::paper()), committed);
    let sum = DcirConfig {
        fusion_mode: dcirnet::model::FusionMode::Sum,
        ..DcirConfig::paper()
    };
    let summed: BTreeMap<String, Vec<usize>> = committed
        .into_iter()
        .filter(|(n, _)| !n.ends_with(".channel_emb.residual.weight"))
        .map(|(n, s)| match s[..] {
            [c, _, 1, 1] if n.ends_with(".channel_emb.channel_embed.0.weight") => {
                (n, vec![c, c, 1, 1])
            }
            _ => (n, s),
        })
        .collect();
    assert_eq!(schema::model(&sum), summed);

    let tiny = schema::model(&DcirConfig::tiny());
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/dcirnet-tiny.safetensors");
    assert_eq!(stored_schema(&WeightStore::open(&bundled).unwrap()), tiny);
    assert_eq!(stored_schema(&common::golden::weights()), tiny);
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
