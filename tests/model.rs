//! The whole DCIRNet (tiny configuration, seeded random weights) end to end against the PyTorch
//! reference's goldens at 224×224, 240×320 and 126×224:
//! - max |gpu − ref| / max |ref| <= 1e-4 for D_ref and D0, and for the fused features, F_dec,
//!   α, β and φ on the way;
//! - the TransCG metrics of the engine's and the reference's D_ref (against the raw depth as a
//!   stand-in ground truth) agree to 1e-5;
//! - two runs give bit-identical output.

mod common;

use common::{ctx, golden};
use dcirnet::eval::metrics::{transcg_image_metrics, Variant};
use dcirnet::testing::golden::{GoldenRun, TOLERANCE};
use dcirnet::{DcirNet, KernelProfile};

fn check(profile: KernelProfile, h: usize, w: usize) {
    let net = DcirNet::from_store(golden::weights()).unwrap();
    let gold = golden::at(h, w);
    let run = GoldenRun::new(ctx(profile), &net, &gold, profile, (h, w)).unwrap();
    let case = |n: &str| format!("{profile} {h}x{w} {n}");
    for (name, err) in run.errors(&gold).unwrap() {
        eprintln!("{}: {err:.2e}", case(name));
        assert!(
            err <= TOLERANCE,
            "{}: max |gpu - ref| / max |ref| = {err:.3e} > {TOLERANCE:.0e}",
            case(name)
        );
    }
    let (out, depth, rgb8) = (&run.completion, &run.depth, &run.rgb);
    // Metrics on both predictions, with the valid raw depth standing in for ground truth. The
    // error metrics agree to 1e-5 (relative). A δ value may differ only by pixels whose ratio lies
    // within float32 noise (1e-5 relative) of the threshold, where a 1e-6 change flips the count.
    let (want, _) = golden::hwc(&gold, "D_ref");
    let mask: Vec<bool> = depth.iter().map(|&d| d > 1e-3).collect();
    let a = transcg_image_metrics(&out.depth, depth, &mask);
    let b = transcg_image_metrics(&want, depth, &mask);
    for v in [Variant::Official, Variant::Strict] {
        let (ma, mb) = (a.get(v).unwrap().as_array(), b.get(v).unwrap().as_array());
        for (x, y) in ma[..3].iter().zip(&mb[..3]) {
            assert!(
                (x - y).abs() <= 1e-5 * y.abs(),
                "{} error metrics {v:?}: {ma:?} vs {mb:?}",
                case("")
            );
        }
        let ratio = |p: f32, g: f32| (p / g).max(g / p);
        for (i, thr) in [1.05f32, 1.10, 1.25].into_iter().enumerate() {
            let mut flips = 0usize;
            for k in (0..depth.len()).filter(|&k| mask[k]) {
                let (ra, rb) = (ratio(out.depth[k], depth[k]), ratio(want[k], depth[k]));
                if (ra < thr) != (rb < thr) {
                    assert!(
                        (rb - thr).abs() <= 1e-5 * thr,
                        "{}: pixel {k} crosses δ{thr} by more than noise ({ra} vs {rb})",
                        case("")
                    );
                    flips += 1;
                }
            }
            let per_pixel = 100.0 / a.pixels as f64;
            assert!(
                (ma[3 + i] - mb[3 + i]).abs() <= flips as f64 * per_pixel + 1e-9,
                "{} δ{thr} {v:?}: {} vs {} with {flips} boundary pixels",
                case(""),
                ma[3 + i],
                mb[3 + i]
            );
        }
    }
    // Determinism.
    let again = run.completer.complete(rgb8, depth).unwrap();
    assert!(
        out.depth
            .iter()
            .zip(&again.depth)
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "{}: runs differ",
        case("D_ref")
    );
}

#[test]
fn tiny_model_matches_reference_224x224() {
    check(KernelProfile::Cpu, 224, 224);
}

#[test]
fn tiny_model_matches_reference_240x320() {
    check(KernelProfile::Cpu, 240, 320);
}

#[test]
fn tiny_model_matches_reference_126x224() {
    check(KernelProfile::Cpu, 126, 224);
}

#[test]
fn tiny_model_gpu_profile_matches_reference_126x224() {
    check(KernelProfile::Gpu, 126, 224);
}

/// The decoder materialises `fpn_bottleneck`'s concatenation only when it fits the binding limit
/// the graph was given (the device's, from the completer), else it reads the levels one by one.
#[test]
fn the_decoder_follows_the_graphs_binding_limit() {
    use dcirnet::graph::{DeviceTraits, Graph, Layout, DEFAULT_BINDING_LIMIT};
    let net = DcirNet::from_store(golden::weights()).unwrap();
    let per_level = |limit: u64| {
        let mut g = Graph::new(KernelProfile::Cpu);
        g.set_device_traits(DeviceTraits {
            binding_limit: limit,
            ..DeviceTraits::default()
        });
        let rgb = g.input("rgb", &[240, 320, 3]);
        let depth = g.input("depth", &[240, 320, 1]);
        g.reshape(rgb, &[240, 320, 3], Layout::Hwc).unwrap();
        g.reshape(depth, &[240, 320, 1], Layout::Hwc).unwrap();
        net.build(&mut g, rgb, depth, (240, 320)).unwrap();
        g.nodes().iter().any(|n| n.label.contains("fpn_up"))
    };
    // The concatenation at 240×320 is 60·80·256·4 = 4.9 MB.
    assert!(!per_level(DEFAULT_BINDING_LIMIT));
    assert!(per_level(4 << 20));
}
