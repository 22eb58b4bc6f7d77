//! Both Swin branches of the tiny configuration against the PyTorch reference's goldens at
//! 224×224, 240×320 and 126×224: every stage output F^0..F^3, per stage
//! max |gpu − ref| / max |ref| <= 1e-4.

mod common;

use common::{assert_close, golden, run_poisoned};
use dcirnet::graph::Graph;
use dcirnet::model::backbone::swin_branch;
use dcirnet::KernelProfile;

const TOL: f64 = 1e-4;

fn check(profile: KernelProfile, h: usize, w: usize) {
    let weights = golden::weights();
    let cfg = weights.config().unwrap();
    let gold = golden::at(h, w);
    let (rgb, _) = golden::hwc(&gold, "rgb");
    let (depth, _) = golden::hwc(&gold, "depth_raw");
    let mut g = Graph::new(profile);
    let rgb_in = g.input("rgb", &[h * w, 3]);
    let depth_in = g.input("depth_raw", &[h * w, 1]);
    let f_rgb = swin_branch(
        &mut g,
        &weights,
        &cfg,
        "backbone_rgb_branch",
        rgb_in,
        (h, w),
    )
    .unwrap();
    let f_dep = swin_branch(
        &mut g,
        &weights,
        &cfg,
        "backbone_xyz_branch",
        depth_in,
        (h, w),
    )
    .unwrap();
    let outs: Vec<_> = f_rgb.iter().chain(&f_dep).map(|f| f.tensor).collect();
    outs.iter().for_each(|&t| g.mark_output(t));
    let got = run_poisoned(profile, &g, &[(rgb_in, &rgb), (depth_in, &depth)], &outs);
    for (i, out) in got.iter().enumerate() {
        let name = if i < 4 {
            format!("F_rgb_{i}")
        } else {
            format!("F_dep_{}", i - 4)
        };
        let (want, _) = golden::hwc(&gold, &name);
        let err = dcirnet::cpu::max_rel_error(out, &want);
        eprintln!("{profile} {h}x{w} {name}: max rel error {err:.2e}");
        assert_close(out, &want, TOL, &format!("{profile} {h}x{w} {name}"));
    }
}

#[test]
fn tiny_backbone_matches_reference_224x224() {
    check(KernelProfile::Cpu, 224, 224);
}

#[test]
fn tiny_backbone_matches_reference_240x320() {
    check(KernelProfile::Cpu, 240, 320);
}

#[test]
fn tiny_backbone_matches_reference_126x224() {
    check(KernelProfile::Cpu, 126, 224);
}

#[test]
fn tiny_backbone_gpu_profile_matches_reference_126x224() {
    check(KernelProfile::Gpu, 126, 224);
}
