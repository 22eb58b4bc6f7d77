//! The fusion modules, the UPerNet decoder and the refinement of the tiny configuration against
//! the PyTorch reference's goldens at 224×224, 240×320 and 126×224, each module fed the
//! reference's own inputs: max |gpu − ref| / max |ref| <= 1e-4 per tensor.

mod common;

use common::{assert_close, golden, run_poisoned};
use dcirnet::graph::{Graph, Layout};
use dcirnet::model::WeightStore;
use dcirnet::KernelProfile;

const TOL: f64 = 1e-4;

/// `[1, C, h, w]` golden tensor → (channels-last data, [h, w, C]).
fn map(store: &WeightStore, name: &str) -> (Vec<f32>, [usize; 3]) {
    let shape = store.shape(name).expect("golden tensor").to_vec();
    let (data, c) = golden::hwc(store, name);
    (data, [shape[2], shape[3], c])
}

fn check(got: &[f32], gold: &WeightStore, name: &str, case: &str) {
    let (want, _) = map(gold, name);
    let err = dcirnet::cpu::max_rel_error(got, &want);
    eprintln!("{case} {name}: max rel error {err:.2e}");
    assert_close(got, &want, TOL, &format!("{case} {name}"));
}

fn fusion_case(profile: KernelProfile, h: usize, w: usize) {
    let weights = golden::weights();
    let cfg = weights.config().unwrap();
    let gold = golden::at(h, w);
    let mut g = Graph::new(profile);
    let mut inputs = Vec::new();
    let mut outs = Vec::new();
    for i in 0..cfg.num_stages() {
        let (r, shape) = map(&gold, &format!("F_rgb_{i}"));
        let (d, _) = map(&gold, &format!("F_dep_{i}"));
        // The backbone hands over tokens [h·w, C]; view them as maps.
        let tr = g.input(&format!("F_rgb_{i}"), &[shape[0] * shape[1], shape[2]]);
        let td = g.input(&format!("F_dep_{i}"), &[shape[0] * shape[1], shape[2]]);
        g.reshape(tr, &shape, Layout::Hwc).unwrap();
        g.reshape(td, &shape, Layout::Hwc).unwrap();
        let p = dcirnet::model::fusion::fusion(&mut g, &weights, &cfg, i, tr, td).unwrap();
        g.mark_output(p);
        outs.push(p);
        inputs.push((tr, r));
        inputs.push((td, d));
    }
    let got = run_poisoned(profile, &g, &inputs, &outs);
    for (i, out) in got.iter().enumerate() {
        check(out, &gold, &format!("P_{i}"), &format!("{profile} {h}x{w}"));
    }
}

#[test]
fn tiny_fusion_matches_reference_224x224() {
    fusion_case(KernelProfile::Cpu, 224, 224);
}

#[test]
fn tiny_fusion_matches_reference_240x320_and_126x224() {
    fusion_case(KernelProfile::Cpu, 240, 320);
    fusion_case(KernelProfile::Cpu, 126, 224);
}

#[test]
fn tiny_fusion_gpu_profile_matches_reference_126x224() {
    fusion_case(KernelProfile::Gpu, 126, 224);
}

fn decoder_case(profile: KernelProfile, h: usize, w: usize, cat: dcirnet::model::decoder::CatMode) {
    let weights = golden::weights();
    let cfg = weights.config().unwrap();
    let gold = golden::at(h, w);
    let mut g = Graph::new(profile);
    let mut inputs = Vec::new();
    let mut ps = Vec::new();
    for i in 0..cfg.num_stages() {
        let (data, shape) = map(&gold, &format!("P_{i}"));
        let t = g.input(&format!("P_{i}"), &shape);
        inputs.push((t, data));
        ps.push(t);
    }
    let dec = dcirnet::model::decoder::decoder(&mut g, &weights, &cfg, &ps, (h, w), cat).unwrap();
    g.mark_output(dec.f_dec);
    g.mark_output(dec.d0);
    let got = run_poisoned(profile, &g, &inputs, &[dec.f_dec, dec.d0]);
    let case = format!("{profile} {h}x{w} {cat:?}");
    check(&got[0], &gold, "F_dec", &case);
    check(&got[1], &gold, "D0", &case);
}

#[test]
fn tiny_decoder_matches_reference_224x224() {
    use dcirnet::model::decoder::CatMode;
    decoder_case(KernelProfile::Cpu, 224, 224, CatMode::Auto);
    decoder_case(KernelProfile::Cpu, 224, 224, CatMode::Fused);
}

#[test]
fn tiny_decoder_matches_reference_240x320_and_126x224() {
    use dcirnet::model::decoder::CatMode;
    decoder_case(KernelProfile::Cpu, 240, 320, CatMode::PerLevel);
    decoder_case(KernelProfile::Cpu, 126, 224, CatMode::Fused);
}

#[test]
fn tiny_decoder_gpu_profile_matches_reference_126x224() {
    use dcirnet::model::decoder::CatMode;
    decoder_case(KernelProfile::Gpu, 126, 224, CatMode::Fused);
}

fn refinement_case(profile: KernelProfile, h: usize, w: usize) {
    let weights = golden::weights();
    let cfg = weights.config().unwrap();
    let gold = golden::at(h, w);
    let mut g = Graph::new(profile);
    let mut inputs = Vec::new();
    let mut input = |g: &mut Graph, name: &str| {
        let (data, shape) = map(&gold, name);
        let t = g.input(name, &shape);
        inputs.push((t, data));
        t
    };
    let f_dec = input(&mut g, "F_dec");
    let rgb = input(&mut g, "rgb");
    let raw = input(&mut g, "depth_raw");
    let d0 = input(&mut g, "D0");
    let r = dcirnet::model::refinement::refinement(&mut g, &weights, &cfg, f_dec, rgb, raw, d0)
        .unwrap();
    let mut names = vec!["phi", "beta", "M", "L", "alpha", "D_ref"];
    let mut outs = vec![r.phi, r.beta, r.m, r.l, r.alpha, r.d_ref];
    if gold.shape("G").is_some() {
        names.push("G");
        outs.push(r.g);
    }
    outs.iter().for_each(|&t| g.mark_output(t));
    let got = run_poisoned(profile, &g, &inputs, &outs);
    for (out, name) in got.iter().zip(&names) {
        check(out, &gold, name, &format!("{profile} {h}x{w}"));
    }
}

#[test]
fn tiny_refinement_matches_reference_224x224() {
    refinement_case(KernelProfile::Cpu, 224, 224);
}

#[test]
fn tiny_refinement_matches_reference_240x320_and_126x224() {
    refinement_case(KernelProfile::Cpu, 240, 320);
    refinement_case(KernelProfile::Cpu, 126, 224);
}

#[test]
fn tiny_refinement_gpu_profile_matches_reference_126x224() {
    refinement_case(KernelProfile::Gpu, 126, 224);
}
