//! `dcirnet eval` on the small dataset trees of `dcirnet::eval::fixtures`: the tables the
//! library computes for the same predictions (raw depth, the hole-filling baseline, the tiny
//! test model), `--limit`, `--split` and a missing root.

mod common;

use common::cli::*;
use dcirnet::io::depth::DepthMap;
use std::ffi::OsStr;
use std::path::Path;

/// The lines of `report` (the library's table) must appear in `out`, in order.
fn assert_table(out: &str, report: &dcirnet::eval::Report) {
    let table = format!("{report:#}");
    assert!(
        out.contains(&table),
        "CLI output:\n{out}\nlibrary:\n{table}"
    );
}

/// The library's predictions for each sample: the model (tiny weights) at the sample size.
fn model_report(samples: Vec<dcirnet::eval::datasets::Sample>) -> dcirnet::eval::Report {
    let ctx = dcirnet::GpuContext::new().unwrap();
    let net = dcirnet::DcirNet::open(tiny_weights()).unwrap();
    let protocol = samples[0].protocol;
    let (w, h) = samples[0].gt.size();
    let c = dcirnet::DepthCompleter::new(
        &ctx,
        &net,
        &dcirnet::CompleterOptions::new(h as usize, w as usize),
    )
    .unwrap();
    let pairs = samples.into_iter().map(|s| {
        let d = c.complete(&s.rgb.data, &s.raw.metres)?.depth;
        Ok((DepthMap::new(w, h, d)?, s))
    });
    dcirnet::eval::evaluate(protocol, pairs).unwrap()
}

fn eval_cli(dataset: &str, root: &Path, extra: &[&str]) -> String {
    let w = tiny_weights();
    let mut args: Vec<&OsStr> = vec![
        "eval".as_ref(),
        "--dataset".as_ref(),
        dataset.as_ref(),
        root.as_os_str(),
        "--weights".as_ref(),
        w.as_os_str(),
        "--precise".as_ref(),
    ];
    args.extend(extra.iter().map(OsStr::new));
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    stdout(&o)
}

#[test]
fn eval_prints_the_library_tables_on_transcg_and_dreds_trees() {
    use dcirnet::eval::baseline::{fill_depth, FillOptions};
    use dcirnet::eval::datasets::{
        DredsDataset, DredsOptions, Split, TransCgDataset, TransCgOptions,
    };
    use dcirnet::eval::fixtures::{write_dreds_tree, write_transcg_tree};
    use dcirnet::eval::{evaluate, Protocol};
    let dir = tempfile::tempdir().unwrap();
    let tc_root = write_transcg_tree(dir.path()).unwrap();
    let dr_root = write_dreds_tree(dir.path()).unwrap();
    let tc: Vec<_> = TransCgDataset::open(&tc_root, Split::Test, &TransCgOptions::default())
        .unwrap()
        .iter()
        .map(|s| s.unwrap())
        .collect();
    let dr: Vec<_> = DredsDataset::open(&dr_root, &DredsOptions::default())
        .unwrap()
        .iter()
        .map(|s| s.unwrap())
        .collect();
    assert_eq!((tc.len(), dr.len()), (2, 2));
    assert_eq!(tc[0].gt.size(), (320, 240));
    assert_eq!(dr[0].gt.size(), (224, 224));
    for (name, root, samples, protocol) in [
        ("transcg", &tc_root, &tc, Protocol::TransCg),
        ("dreds", &dr_root, &dr, Protocol::Dreds),
    ] {
        // raw: the sensor depth scored as the prediction.
        let raw = evaluate(
            protocol,
            samples.iter().map(|s| Ok((s.raw.clone(), s.clone()))),
        )
        .unwrap();
        let out = eval_cli(name, root, &["--method", "raw"]);
        assert!(out.contains("2 samples, 2 evaluated"), "{out}");
        assert_table(&out, &raw);
        // fill: the classical baseline.
        let fill = evaluate(
            protocol,
            samples.iter().map(|s| {
                Ok((
                    fill_depth(&s.rgb, &s.raw, &FillOptions::default())?,
                    s.clone(),
                ))
            }),
        )
        .unwrap();
        assert_ne!(fill, raw);
        assert_table(&eval_cli(name, root, &["--method", "fill"]), &fill);
        // model: the tiny network at the protocol size.
        let model = model_report(samples.clone());
        assert_table(&eval_cli(name, root, &[]), &model);
        // --limit.
        let one = evaluate(
            protocol,
            samples[..1].iter().map(|s| Ok((s.raw.clone(), s.clone()))),
        )
        .unwrap();
        let out = eval_cli(name, root, &["--method", "raw", "--limit", "1"]);
        assert!(out.contains("2 samples, 1 evaluated"), "{out}");
        assert_table(&out, &one);
    }
    // The paper's precision without --precise; the train split; a missing root.
    let o = run(&[
        "eval",
        "--dataset",
        "transcg",
        tc_root.to_str().unwrap(),
        "--method",
        "raw",
        "--split",
        "train",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("TransCG train split"), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("| official |      1 |"),
        "{}",
        stdout(&o)
    );
    let o = run(&[
        "eval",
        "--dataset",
        "dreds",
        dir.path().join("nowhere").to_str().unwrap(),
        "--method",
        "raw",
    ]);
    assert_one_line_error(&o, &["nowhere", "not a directory"]);
}
