//! The kernels of the fusion module, the UPerNet decoder and the CSPN++ refinement against their
//! CPU oracles (f64), on random shapes (odd sizes and channel counts that are multiples of no
//! tile included) and random values, in both kernel profiles where the kernel has two designs,
//! with every intermediate and output poisoned (NaN) before the run.
//!
//! Metric: max |gpu − ref| / max(max |ref|, 1e-30) <= 1e-5.

mod common;

use common::{assert_close, rng, run_poisoned, size, values};
use dcirnet::cpu::conv::{Conv, Map};
use dcirnet::graph::{DeviceTraits, Graph, TensorId};
use dcirnet::ops::conv::{self, BatchNorm, ConvInput, ConvParams, ConvSpec, Segment};
use dcirnet::ops::gemm::{self, Act};
use dcirnet::ops::texels;
use dcirnet::{cpu, KernelProfile};
use rand::rngs::SmallRng;
use rand::Rng;

const TOL: f64 = 1e-5;

fn random_map(r: &mut SmallRng, h: usize, w: usize, c: usize) -> Map {
    Map::new(h, w, c, values(r, h * w * c, 1.0))
}

fn random_bn(r: &mut SmallRng, c: usize) -> BatchNorm {
    BatchNorm::new(
        (0..c).map(|_| r.random_range(0.5..1.5)).collect(),
        values(r, c, 0.2),
        values(r, c, 0.2),
        (0..c).map(|_| r.random_range(0.5..2.0)).collect(),
    )
}

struct ConvCase {
    h: usize,
    w: usize,
    cin: usize,
    cout: usize,
    k: usize,
    stride: usize,
    pad: usize,
    bias: bool,
    bn: bool,
    act: Act,
    residual: bool,
}

/// Checks one conv against the CPU oracle; returns the kernel variants its dispatches ran.
fn check_conv(profile: KernelProfile, case: &ConvCase, salt: u64) -> Vec<String> {
    check_conv_reading(profile, case, salt, false)
}

/// Whether one of `kernels` (variant keys, `shader[defines]`) is of `shader`.
fn uses(kernels: &[String], shader: &str) -> bool {
    kernels.iter().any(|k| k.split('[').next() == Some(shader))
}

/// [`check_conv`], with `texels`: the conv reads channels 4.. of a map 8 channels wider, moved
/// into a texture-held tensor first (`ops::texels`); the moved copy is checked too, exactly.
fn check_conv_reading(
    profile: KernelProfile,
    case: &ConvCase,
    salt: u64,
    texels: bool,
) -> Vec<String> {
    let mut r = rng(salt);
    let ConvCase {
        h,
        w,
        cin,
        cout,
        k,
        stride,
        pad,
        ..
    } = *case;
    let x = random_map(&mut r, h, w, cin);
    let scale = 1.0 / ((cin * k * k) as f32).sqrt();
    let weight = values(&mut r, cout * cin * k * k, scale);
    let bias = values(&mut r, cout, 0.5);
    let bn = random_bn(&mut r, cout);
    let oh = (h + 2 * pad - k) / stride + 1;
    let ow = (w + 2 * pad - k) / stride + 1;
    let res = values(&mut r, oh * ow * cout, 1.0);

    let mut g = Graph::new(profile);
    let margin = if texels { 4 } else { 0 };
    let wide = texels.then(|| random_map(&mut r, h, w, cin + 2 * margin));
    let tx = g.input("x", &[h, w, cin + 2 * margin]);
    let a = if texels {
        texels::to_texels(&mut g, tx, (margin, cin), "x.texels").unwrap()
    } else {
        tx
    };
    let tr = g.input("res", &[oh, ow, cout]);
    let cw = conv::conv_weight(
        &mut g,
        "conv",
        &[cout, cin, k, k],
        &weight,
        case.bias.then_some(&bias[..]),
        case.bn.then_some(&bn),
    )
    .unwrap();
    let spec = ConvSpec {
        stride,
        pad,
        act: case.act,
        residual: case.residual.then_some(tr),
    };
    let out = conv::conv2d(&mut g, a, &cw, spec, "conv").unwrap();
    assert_eq!(g.shape(out), [oh, ow, cout]);
    let x = match &wide {
        Some(wide) => slice_channels(wide, margin, cin),
        None => x,
    };
    let kernels = g
        .nodes()
        .iter()
        .flat_map(|n| n.dispatches.iter().map(|d| d.kernel.to_string()))
        .collect();
    g.mark_output(out);
    if texels {
        g.mark_output(a);
    }
    let mut inputs: Vec<(TensorId, &[f32])> =
        vec![(tx, wide.as_ref().map_or(&x.data, |w| &w.data))];
    if case.residual {
        inputs.push((tr, &res));
    }
    let mut outs = run_poisoned(profile, &g, &inputs, &[out, a][..1 + texels as usize]);
    let got = outs.remove(0);
    if texels {
        assert_eq!(
            outs[0],
            x.data,
            "the texture-held copy of channels {margin}..{}",
            margin + cin
        );
    }
    let want = cpu::conv::conv2d(
        &x,
        &Conv {
            weight: &weight,
            shape: (cout, cin, k, k),
            bias: case.bias.then_some(&bias[..]),
            bn: case.bn.then_some(&bn),
            stride,
            pad,
            act: case.act,
        },
        case.residual.then_some(&res[..]),
    );
    assert_close(
        &got,
        &want.data,
        TOL,
        &format!(
            "{profile} conv {h}x{w} {cin}->{cout} k={k} s={stride} pad={pad} bias={} bn={} act={:?} \
             res={}",
            case.bias, case.bn, case.act, case.residual
        ),
    );
    kernels
}

fn conv_cases(r: &mut SmallRng) -> Vec<ConvCase> {
    vec![
        // 3x3 ConvModule: vec4 channels, BN folded, ReLU.
        ConvCase {
            h: size(r, 5, 19),
            w: size(r, 5, 23),
            cin: 4 * size(r, 2, 12),
            cout: 4 * size(r, 2, 20),
            k: 3,
            stride: 1,
            pad: 1,
            bias: false,
            bn: true,
            act: Act::Relu,
            residual: false,
        },
        // Channels that are multiples of nothing, 5x5, bias, SiLU.
        ConvCase {
            h: size(r, 3, 17),
            w: size(r, 3, 17),
            cin: 4 * size(r, 0, 6) + 3,
            cout: 2 * size(r, 1, 20) + 1,
            k: 5,
            stride: 1,
            pad: 2,
            bias: true,
            bn: false,
            act: Act::Silu,
            residual: false,
        },
        // Stride 2 on an odd map, residual, no activation.
        ConvCase {
            h: 2 * size(r, 3, 9) + 1,
            w: 2 * size(r, 3, 11) + 1,
            cin: 4 * size(r, 1, 8),
            cout: 4 * size(r, 1, 12),
            k: 3,
            stride: 2,
            pad: 1,
            bias: true,
            bn: true,
            act: Act::None,
            residual: true,
        },
        // 7x7 single-output conv, BN, SiLU (the fusion module's CBS).
        ConvCase {
            h: size(r, 4, 15),
            w: size(r, 4, 15),
            cin: 4 * size(r, 2, 16),
            cout: 1,
            k: 7,
            stride: 1,
            pad: 3,
            bias: false,
            bn: true,
            act: Act::Silu,
            residual: false,
        },
    ]
}

#[test]
fn conv2d_matches_reference_in_both_profiles() {
    for profile in KernelProfile::ALL {
        let mut r = rng(1000 + profile as u64);
        for (i, case) in conv_cases(&mut r).iter().enumerate() {
            check_conv(profile, case, 1100 + i as u64);
        }
    }
}

/// Narrow stride-1 3×3 and 7×7 convs, which the CPU profile runs as strip convs
/// (`gemm::StripConv`): the refinement's N = 3, 8 and 24, the fusion gates' 7×7 N = 6 and Ns
/// that are no multiple of 4, vec4 and scalar channels, pads from 0 to 3, maps whose width and
/// height leave the last strip and the last group of 16 rows partly outside the image (or have
/// fewer than 16 rows), every epilogue.
#[test]
fn narrow_conv_matches_reference_in_both_profiles() {
    for profile in KernelProfile::ALL {
        let mut r = rng(1400 + profile as u64);
        let small = (size(&mut r, 4, 15), size(&mut r, 4, 15));
        let mut case = |k, cin, cout, pad, act, residual: bool| ConvCase {
            h: size(&mut r, 17, 40),
            w: size(&mut r, 17, 53),
            cin,
            cout,
            k,
            stride: 1,
            pad,
            bias: true,
            bn: !residual,
            act,
            residual,
        };
        let cases = [
            case(3, 16, 3, 1, Act::Relu, true),
            case(3, 4 * 2 + 3, 8, 1, Act::Silu, false),
            case(3, 20, 24, 0, Act::Gelu, false),
            case(3, 7, 5, 1, Act::None, true),
            case(3, 64, 1, 1, Act::Relu, false),
            case(7, 64, 6, 3, Act::Silu, false),
            case(7, 9, 3, 2, Act::None, true),
            // Fewer than 16 rows (the fusion gates' deepest stage is 8x10): whole SIMD batches
            // of a workgroup's rows lie past the image.
            ConvCase {
                h: small.0,
                w: small.1,
                ..case(7, 32, 6, 3, Act::Relu, false)
            },
            // A map of one workgroup of strips keeps 4 columns, so that two workgroups share it.
            ConvCase {
                h: small.0,
                w: small.1,
                ..case(3, 16, 8, 1, Act::Relu, false)
            },
        ];
        for (i, case) in cases.iter().enumerate() {
            let kernels = check_conv(profile, case, 1500 + i as u64);
            let cpu = profile == KernelProfile::Cpu;
            let what = format!("{profile} {}->{}: {kernels:?}", case.cin, case.cout);
            assert_eq!(uses(&kernels, "conv_strip_cpu"), cpu, "{what}");
            // 3×3 convs whose column quads pair up take the 8-column strip, on a map of more
            // than one workgroup of strips (16 pixels of a row × 16 rows).
            let workgroups = case.w.div_ceil(16) * case.h.div_ceil(16);
            let wide =
                cpu && case.k == 3 && case.cout.div_ceil(4).is_multiple_of(2) && workgroups > 1;
            assert_eq!(kernels.iter().any(|k| k.contains("TN4=2")), wide, "{what}");
        }
    }
}

/// Convs of three outputs packed to four channels, as the refinement's convmask, convck and
/// convct heads are: the CPU profile's strip conv then accumulates three columns (`C3`). The
/// three channels against the oracle, the fourth is the zero weights' sum (0) plus the residual;
/// 3×3 and 7×7, vec4 and scalar channels, outputs poisoned first.
#[test]
fn three_output_conv_packed_to_four_matches_reference_in_both_profiles() {
    for profile in KernelProfile::ALL {
        let mut r = rng(1600 + profile as u64);
        for (i, (k, cin, residual)) in [(3, 16, false), (3, 9, true), (7, 12, true)]
            .into_iter()
            .enumerate()
        {
            let (h, w) = (size(&mut r, 5, 37), size(&mut r, 5, 41));
            let x = random_map(&mut r, h, w, cin);
            let scale = 1.0 / ((cin * k * k) as f32).sqrt();
            let weight = values(&mut r, 3 * cin * k * k, scale);
            let bias = values(&mut r, 3, 0.5);
            let res = random_map(&mut r, h, w, 4);
            let mut g = Graph::new(profile);
            let tx = g.input("x", &[h, w, cin]);
            let tr = g.input("res", &[h, w, 4]);
            let p =
                ConvParams::new("w", &[3, cin, k, k], weight.clone(), Some(bias.clone())).unwrap();
            let seg = [Segment { cin, padded: cin }];
            let cw = conv::conv_weight_from(&mut g, "w", &p, &seg, 4).unwrap();
            assert_eq!((cw.cout, cw.n), (3, 4));
            let spec = ConvSpec {
                residual: residual.then_some(tr),
                ..ConvSpec::same(k, Act::Relu)
            };
            let out = conv::conv2d(&mut g, tx, &cw, spec, "conv").unwrap();
            let keys: Vec<String> = g
                .nodes()
                .iter()
                .flat_map(|n| n.dispatches.iter().map(|d| d.kernel.to_string()))
                .collect();
            let c3 = keys
                .iter()
                .any(|k| k.contains("conv_strip_cpu") && k.contains("C3"));
            assert_eq!(c3, profile == KernelProfile::Cpu, "{profile}: {keys:?}");
            g.mark_output(out);
            let mut inputs: Vec<(TensorId, &[f32])> = vec![(tx, &x.data)];
            if residual {
                inputs.push((tr, &res.data));
            }
            let got = run_poisoned(profile, &g, &inputs, &[out]).remove(0);
            let res3 = slice_channels(&res, 0, 3);
            let want = cpu::conv::conv2d(
                &x,
                &Conv {
                    weight: &weight,
                    shape: (3, cin, k, k),
                    bias: Some(&bias),
                    bn: None,
                    stride: 1,
                    pad: k / 2,
                    act: Act::Relu,
                },
                residual.then_some(&res3.data[..]),
            );
            let got_map = Map::new(h, w, 4, got);
            let case = format!("{profile} case {i}: {h}x{w} {cin}->3 k={k} res={residual}");
            assert_close(&slice_channels(&got_map, 0, 3).data, &want.data, TOL, &case);
            let fourth = slice_channels(&got_map, 3, 1).data;
            let want_fourth = if residual {
                slice_channels(&res, 3, 1).data
            } else {
                vec![0.0; h * w]
            };
            assert_eq!(fourth, want_fourth, "{case}: the padding channel");
        }
    }
}

/// Convs reading a texture-held map (the CPU profile's `A_TEXTURE` GEMM, as the refinement's
/// full-resolution convs read theirs): random sizes, vec4 channels, strides 1 and 2, 3×3, 5×5 and
/// 1×1 kernels, Ns that are no multiple of 4 or 16 (which a buffer read would give to a strip
/// conv), every epilogue; and the GPU profile refusing such an input by name.
#[test]
fn conv_from_a_texture_held_map_matches_reference() {
    let mut r = rng(1700);
    let mut case = |k, stride, cin, cout, act, residual: bool| ConvCase {
        h: size(&mut r, 5, 41),
        w: size(&mut r, 5, 37),
        cin,
        cout,
        k,
        stride,
        pad: k / 2,
        bias: residual,
        bn: !residual,
        act,
        residual,
    };
    let cases = [
        case(3, 1, 16, 80, Act::Relu, false),
        case(3, 1, 16, 3, Act::None, true),
        case(3, 2, 8, 20, Act::Silu, true),
        case(5, 1, 12, 7, Act::Gelu, false),
        case(1, 1, 32, 48, Act::None, false),
        // No bias and no residual: the unread epilogue slots bind neither A nor B (both
        // texture-held) but the graph's placeholder.
        ConvCase {
            bn: false,
            ..case(3, 1, 8, 8, Act::None, false)
        },
    ];
    for (i, case) in cases.iter().enumerate() {
        let kernels = check_conv_reading(KernelProfile::Cpu, case, 1710 + i as u64, true);
        assert!(
            uses(&kernels, "texels") && uses(&kernels, "gemm_cpu"),
            "{}->{}: {kernels:?}",
            case.cin,
            case.cout
        );
    }
    let mut g = Graph::new(KernelProfile::Gpu);
    let x = g.input("x", &[9, 7, 8]);
    let t = texels::to_texels(&mut g, x, (0, 8), "x.texels").unwrap();
    let cw = conv::conv_weight(&mut g, "w", &[4, 8, 3, 3], &[0.0; 288], None, None).unwrap();
    let err = conv::conv2d(&mut g, t, &cw, ConvSpec::same(3, Act::None), "conv")
        .unwrap_err()
        .to_string();
    assert!(err.contains("x.texels") && err.contains("texture"), "{err}");
    let mut g = Graph::new(KernelProfile::Cpu);
    let x = g.input("x", &[9, 7, 8]);
    let t = texels::to_texels(&mut g, x, (0, 8), "x.texels").unwrap();
    let lw = gemm::linear_weight(&mut g, "w", &[0.0; 32], 4, 8, None).unwrap();
    let err = gemm::linear(&mut g, t, &lw, gemm::Epilogue::default(), "fc")
        .unwrap_err()
        .to_string();
    assert!(err.contains("x.texels") && err.contains("Linear"), "{err}");
}

/// The CPU reference of a 3×3, stride-1, same-padded conv of `x` with a bias.
fn same_conv3x3(
    x: &Map,
    weight: &[f32],
    cout: usize,
    bias: &[f32],
    bn: Option<&BatchNorm>,
    act: Act,
) -> Map {
    let conv = Conv {
        weight,
        shape: (cout, x.c, 3, 3),
        bias: Some(bias),
        bn,
        stride: 1,
        pad: 1,
        act,
    };
    cpu::conv::conv2d(x, &conv, None)
}

/// A conv over [x0, resize(x1), resize(x2 channels 4..8), resize(x3)] read through the
/// multi-input A-read, against resize + concat + conv on the CPU; with a random N and N = 3.
#[test]
fn conv2d_over_resized_inputs_matches_reference_in_both_profiles() {
    for profile in KernelProfile::ALL {
        let mut r = rng(1200 + profile as u64);
        for narrow in [false, true] {
            let (gh, gw) = (size(&mut r, 6, 17), size(&mut r, 6, 19));
            let x0 = random_map(&mut r, gh, gw, 8);
            // Upsampled by about 2, at a ratio that is not an integer.
            let x1 = random_map(&mut r, gh.div_ceil(2), gw / 2 + 1, 12);
            // Downsampled; only channels 4..8 of 12 are read.
            let x2 = random_map(&mut r, 2 * gh + 1, gw + 3, 12);
            // Three channels: the scalar A-read.
            let (h3, w3) = (size(&mut r, 1, 5), size(&mut r, 1, 5));
            let x3 = random_map(&mut r, h3, w3, 3);
            let cin = 8 + 12 + 4 + 3;
            // N = 3: the CPU profile's strip conv, accumulating over the inputs.
            let cout = if narrow { 3 } else { 4 * size(&mut r, 2, 10) };
            let weight = values(&mut r, cout * cin * 9, 1.0 / (cin as f32 * 9.0).sqrt());
            let bias = values(&mut r, cout, 0.5);
            let bn = random_bn(&mut r, cout);

            let mut g = Graph::new(profile);
            let t: Vec<TensorId> = [&x0, &x1, &x2, &x3]
                .iter()
                .enumerate()
                .map(|(i, m)| g.input(&format!("x{i}"), &[m.h, m.w, m.c]))
                .collect();
            let p = ConvParams::new(
                "cat",
                &[cout, cin, 3, 3],
                weight.clone(),
                Some(bias.clone()),
            )
            .unwrap()
            .fold_bn("cat", &bn)
            .unwrap();
            let segs: Vec<Segment> = [8, 12, 4, 3]
                .iter()
                .map(|&c| Segment { cin: c, padded: c })
                .collect();
            let cw = conv::conv_weight_from(&mut g, "cat", &p, &segs, 1).unwrap();
            let ins = [
                ConvInput::from(t[0]),
                t[1].into(),
                ConvInput {
                    tensor: t[2],
                    channels: Some((4, 4)),
                },
                t[3].into(),
            ];
            let out = conv::conv2d_cat(
                &mut g,
                &ins,
                Some((gh, gw)),
                &cw,
                ConvSpec::same(3, Act::Relu),
                "cat",
            )
            .unwrap();
            g.mark_output(out);
            let got = run_poisoned(
                profile,
                &g,
                &[
                    (t[0], &x0.data),
                    (t[1], &x1.data),
                    (t[2], &x2.data),
                    (t[3], &x3.data),
                ],
                &[out],
            )
            .remove(0);

            let x2s = Map::new(
                x2.h,
                x2.w,
                4,
                x2.data
                    .chunks(12)
                    .flat_map(|px| px[4..8].to_vec())
                    .collect(),
            );
            let up = |m: &Map| cpu::resize::bilinear(m, gh, gw);
            let cat = cpu::conv::concat(&[&x0, &up(&x1), &up(&x2s), &up(&x3)]);
            let want = same_conv3x3(&cat, &weight, cout, &bias, Some(&bn), Act::Relu);
            assert_close(
                &got,
                &want.data,
                TOL,
                &format!("{profile} conv over resized inputs grid {gh}x{gw} cout={cout}"),
            );
        }
    }
}

/// A deep conv over two inputs, one resized, whose small output gets split-K in the GPU profile
/// (each input's GEMM into parts, the sum adding to C and applying the epilogue on the last),
/// against resize + concat + conv on the CPU; in the GPU profile also with f16 weights (the
/// reference then on the weights rounded to f16).
#[test]
fn conv2d_cat_with_split_k_matches_reference_in_both_profiles() {
    let f16_device = DeviceTraits::of(common::ctx(KernelProfile::Gpu).device()).shader_f16;
    let runs = [
        (KernelProfile::Cpu, false),
        (KernelProfile::Gpu, false),
        (KernelProfile::Gpu, true),
    ];
    for (profile, f16) in runs.into_iter().filter(|&(_, f16)| !f16 || f16_device) {
        let mut r = rng(1300 + profile as u64);
        let (gh, gw) = (size(&mut r, 5, 9), size(&mut r, 5, 9));
        let (c0, c1) = (4 * size(&mut r, 30, 36), 4 * size(&mut r, 29, 34) + 2);
        let x0 = random_map(&mut r, gh, gw, c0);
        let x1 = random_map(&mut r, gh / 2 + 1, gw.div_ceil(2), c1);
        let cout = 4 * size(&mut r, 4, 9) + 1;
        let cin = c0 + c1;
        let weight = values(&mut r, cout * cin * 9, 1.0 / (cin as f32 * 9.0).sqrt());
        let bias = values(&mut r, cout, 0.5);
        if profile == KernelProfile::Gpu {
            for c in [c0, c1] {
                let split = gemm::SplitK::for_problem(profile, gh * gw, cout, 9 * c);
                assert!(
                    split.is_some_and(|s| s.splits >= 4),
                    "{c} channels: {split:?}"
                );
            }
        }
        let mut g = Graph::new(profile);
        if f16 {
            g.set_device_traits(DeviceTraits::of(common::ctx(profile).device()));
            g.set_f16_storage(true).unwrap();
        }
        let t0 = g.input("x0", &[gh, gw, c0]);
        let t1 = g.input("x1", &[x1.h, x1.w, c1]);
        let p = ConvParams::new(
            "cat",
            &[cout, cin, 3, 3],
            weight.clone(),
            Some(bias.clone()),
        )
        .unwrap();
        let segs = [c0, c1].map(|c| Segment { cin: c, padded: c });
        let cw = conv::conv_weight_from(&mut g, "cat", &p, &segs, 1).unwrap();
        let ins = [ConvInput::from(t0), t1.into()];
        let spec = ConvSpec::same(3, Act::Gelu);
        let out = conv::conv2d_cat(&mut g, &ins, Some((gh, gw)), &cw, spec, "cat").unwrap();
        g.mark_output(out);
        let got = run_poisoned(profile, &g, &[(t0, &x0.data), (t1, &x1.data)], &[out]).remove(0);
        let cat = cpu::conv::concat(&[&x0, &cpu::resize::bilinear(&x1, gh, gw)]);
        let weight: Vec<f32> = if f16 {
            weight
                .iter()
                .map(|&v| half::f16::from_f32(v).to_f32())
                .collect()
        } else {
            weight
        };
        let want = same_conv3x3(&cat, &weight, cout, &bias, None, Act::Gelu);
        assert_close(
            &got,
            &want.data,
            TOL,
            &format!(
                "{profile} split-K conv over {c0}+{c1} channels, grid {gh}x{gw} cout={cout} \
                 f16 weights={f16}"
            ),
        );
    }
}

fn slice_channels(m: &Map, off: usize, n: usize) -> Map {
    Map::new(
        m.h,
        m.w,
        n,
        m.data
            .chunks(m.c)
            .flat_map(|px| px[off..off + n].to_vec())
            .collect(),
    )
}

#[test]
fn resize_pool_and_concat_match_reference() {
    use dcirnet::ops::resize;
    let profile = KernelProfile::Cpu;
    let mut r = rng(1300);
    let (h, w) = (size(&mut r, 3, 13), size(&mut r, 3, 17));
    let (oh, ow) = (size(&mut r, 2 * h, 4 * h), size(&mut r, w + 1, 3 * w));
    let a = random_map(&mut r, h, w, 8);
    let add = random_map(&mut r, oh, ow, 8);
    let b = random_map(&mut r, oh + 3, ow, 5);
    let pw = size(&mut r, 5, 11);
    let pin = random_map(&mut r, 4, pw, 12);
    let (ch, cw) = (size(&mut r, 2, 9), size(&mut r, 2, 9));
    let c1 = random_map(&mut r, ch, cw, 4);

    let mut g = Graph::new(profile);
    let ta = g.input("a", &[h, w, 8]);
    let tadd = g.input("add", &[oh, ow, 8]);
    let tb = g.input("b", &[b.h, b.w, 5]);
    let tp = g.input("p", &[pin.h, pin.w, 12]);
    let tc1 = g.input("c1", &[c1.h, c1.w, 4]);
    let up = resize::resize(&mut g, ta, (oh, ow), Some(tadd), "up").unwrap();
    let down = resize::resize(&mut g, tb, (h, w), None, "down").unwrap();
    let mut pools = Vec::new();
    for s in [1, 2, 3, 6] {
        pools.push(resize::adaptive_avg_pool(&mut g, tp, (s, s), &format!("pool{s}")).unwrap());
    }
    // Channels 8 + 4 + 5 = 17, padded to 20.
    let cat = resize::concat(&mut g, &[ta, tc1, tb], (h, w), 4, "cat").unwrap();
    assert_eq!(g.shape(cat), [h, w, 20]);
    let mut outs = vec![up, down, cat];
    outs.extend(&pools);
    for &o in &outs {
        g.mark_output(o);
    }
    let got = run_poisoned(
        profile,
        &g,
        &[
            (ta, &a.data),
            (tadd, &add.data),
            (tb, &b.data),
            (tp, &pin.data),
            (tc1, &c1.data),
        ],
        &outs,
    );
    let want_up: Vec<f32> = cpu::resize::bilinear(&a, oh, ow)
        .data
        .iter()
        .zip(&add.data)
        .map(|(x, y)| (*x as f64 + *y as f64) as f32)
        .collect();
    assert_close(
        &got[0],
        &want_up,
        TOL,
        &format!("resize+add {h}x{w} -> {oh}x{ow}"),
    );
    let want_down = cpu::resize::bilinear(&b, h, w);
    assert_close(&got[1], &want_down.data, TOL, "resize down, 5 channels");
    let zeros = Map::new(h, w, 3, vec![0.0; h * w * 3]);
    let want_cat = cpu::conv::concat(&[&a, &cpu::resize::bilinear(&c1, h, w), &want_down, &zeros]);
    assert_close(
        &got[2],
        &want_cat.data,
        TOL,
        "concat of resized maps, padded",
    );
    for (i, s) in [1, 2, 3, 6].iter().enumerate() {
        let want = cpu::resize::adaptive_avg_pool(&pin, *s, *s);
        assert_close(
            &got[3 + i],
            &want.data,
            TOL,
            &format!("adaptive pool {}x{} -> {s}", pin.h, pin.w),
        );
    }
    // PyTorch's bins for 4 rows into 6 (126x224 stage 3, docs/design.md#shapes).
    let bins: Vec<_> = (0..6).map(|o| cpu::resize::pool_bin(o, 4, 6)).collect();
    assert_eq!(bins, [(0, 1), (0, 2), (1, 2), (2, 3), (2, 4), (3, 4)]);
}

/// The concatenation written straight into texels (`texels::concat`): up to four maps, some of
/// the grid's size (copied), some smaller or larger (resized), channel counts that split a texel
/// between maps, zero channels after the last; the output poisoned first. Then the limits.
#[test]
fn texel_concat_matches_reference() {
    let profile = KernelProfile::Cpu;
    let mut r = rng(1350);
    for maps in 1..=texels::CONCAT_MAPS {
        let (h, w) = (size(&mut r, 3, 21), size(&mut r, 3, 25));
        let mut ins = Vec::new();
        for m in 0..maps {
            let (mh, mw) = match m {
                0 => (size(&mut r, 1, h), size(&mut r, 1, w)),
                1 => (size(&mut r, h, 2 * h), size(&mut r, 1, 2 * w)),
                _ => (h, w),
            };
            let c = match m {
                0 => 4 * size(&mut r, 1, 3),
                _ => size(&mut r, 1, 5),
            };
            ins.push(random_map(&mut r, mh, mw, c));
        }
        let mut g = Graph::new(profile);
        let ts: Vec<TensorId> = ins
            .iter()
            .enumerate()
            .map(|(i, m)| g.input(&format!("m{i}"), &[m.h, m.w, m.c]))
            .collect();
        let cat = texels::concat(&mut g, &ts, (h, w), "cat").unwrap();
        let real: usize = ins.iter().map(|m| m.c).sum();
        let total = real.next_multiple_of(4);
        assert_eq!(g.shape(cat), [h, w, total]);
        assert!(g.info(cat).in_texture());
        g.mark_output(cat);
        let data: Vec<(TensorId, &[f32])> = ts
            .iter()
            .zip(&ins)
            .map(|(&t, m)| (t, &m.data[..]))
            .collect();
        let got = run_poisoned(profile, &g, &data, &[cat]);
        let resized: Vec<Map> = ins.iter().map(|m| cpu::resize::bilinear(m, h, w)).collect();
        let zeros = Map::new(h, w, total - real, vec![0.0; h * w * (total - real)]);
        let mut parts: Vec<&Map> = resized.iter().collect();
        parts.push(&zeros);
        let want = cpu::conv::concat(&parts);
        let shapes: Vec<_> = ins.iter().map(|m| (m.h, m.w, m.c)).collect();
        assert_close(&got[0], &want.data, TOL, &format!("{shapes:?} -> {h}x{w}"));
    }
    let mut g = Graph::new(profile);
    let x = g.input("x", &[4, 4, 2]);
    let err = texels::concat(&mut g, &[x; 5], (4, 4), "cat5")
        .unwrap_err()
        .to_string();
    assert!(err.contains("cat5") && err.contains("5 maps"), "{err}");
    assert!(texels::concat(&mut g, &[], (4, 4), "none").is_err());
}

#[test]
fn depthwise_matches_reference() {
    use dcirnet::ops::depthwise;
    let profile = KernelProfile::Cpu;
    let mut r = rng(1400);
    for (c, relu) in [
        (4 * size(&mut r, 1, 24), true),
        (2 * size(&mut r, 1, 10) + 1, false),
    ] {
        let (h, w) = (size(&mut r, 1, 21), size(&mut r, 2, 23));
        let x = random_map(&mut r, h, w, c);
        let wt = values(&mut r, c * 9, 0.5);
        let b = values(&mut r, c, 0.5);
        let mut g = Graph::new(profile);
        let tx = g.input("x", &[h, w, c]);
        let dw = depthwise::depthwise_weight(&mut g, "dw", &wt, Some(&b)).unwrap();
        let out = depthwise::depthwise3x3(&mut g, tx, &dw, relu, "dw").unwrap();
        g.mark_output(out);
        let got = run_poisoned(profile, &g, &[(tx, &x.data)], &[out]).remove(0);
        let act = if relu { Act::Relu } else { Act::None };
        let want = cpu::conv::depthwise3x3(&x, &wt, Some(&b), act);
        assert_close(
            &got,
            &want.data,
            TOL,
            &format!("depthwise {h}x{w}x{c} relu={relu}"),
        );
    }
}

/// The fusion module's single-output CBS convs and its gating, both gates and both modes, the
/// softmax statistics with and without subgroups.
#[test]
fn fusion_gating_matches_reference_in_both_profiles() {
    use dcirnet::ops::fusion_gate::{self as fg, Gate, Mode};
    let has_subgroups = DeviceTraits::of(common::ctx(KernelProfile::Gpu).device()).subgroups;
    let mut cases = vec![
        (KernelProfile::Cpu, Gate::Sigmoid, Mode::Concat, true, false),
        (
            KernelProfile::Cpu,
            Gate::Softmax,
            Mode::Concat,
            false,
            false,
        ),
        (KernelProfile::Cpu, Gate::Sigmoid, Mode::Sum, false, false),
        (KernelProfile::Cpu, Gate::Softmax, Mode::Sum, true, false),
        (KernelProfile::Gpu, Gate::Sigmoid, Mode::Concat, true, false),
        (KernelProfile::Gpu, Gate::Softmax, Mode::Sum, false, false),
    ];
    if has_subgroups {
        cases.push((KernelProfile::Gpu, Gate::Softmax, Mode::Concat, true, true));
    } else {
        eprintln!("the test device has no subgroups: the SUBGROUP softmax statistics are not run");
    }
    for (i, &(profile, gate, mode, vec4, subgroups)) in cases.iter().enumerate() {
        let mut r = rng(1500 + i as u64);
        let c = if vec4 {
            4 * size(&mut r, 2, 12)
        } else {
            2 * size(&mut r, 2, 12) + 1
        };
        // Softmax over few positions keeps the gates far from 0 (a spatial softmax over h·w
        // positions scales every feature by about 1/(h·w)).
        // The subgroup statistics over more positions than their 256 invocations.
        let (h, w) = if subgroups {
            (size(&mut r, 17, 23), size(&mut r, 17, 29))
        } else {
            (size(&mut r, 3, 19), size(&mut r, 3, 23))
        };
        let rm = random_map(&mut r, h, w, c);
        let dm = random_map(&mut r, h, w, c);
        type Layer = (Vec<f32>, (usize, usize, usize, usize), BatchNorm);
        let mut ws: Vec<Layer> = Vec::new();
        for k in [3, 3, 7, 3, 3, 7] {
            let scale = 2.0 / ((c * k * k) as f32).sqrt();
            ws.push((
                values(&mut r, c * k * k, scale),
                (1, c, k, k),
                random_bn(&mut r, 1),
            ));
        }
        for _ in 0..2 {
            ws.push((values(&mut r, 50, 0.4), (1, 2, 5, 5), random_bn(&mut r, 1)));
        }
        let convs: Vec<Conv> = ws
            .iter()
            .map(|(wt, shape, bn)| Conv {
                weight: wt,
                shape: *shape,
                bias: None,
                bn: Some(bn),
                stride: 1,
                pad: shape.2 / 2,
                act: Act::Silu,
            })
            .collect();
        let params: Vec<ConvParams> = ws
            .iter()
            .map(|(wt, (o, ci, kh, kw), bn)| {
                ConvParams::new("f", &[*o, *ci, *kh, *kw], wt.clone(), None)
                    .unwrap()
                    .fold_bn("f", bn)
                    .unwrap()
            })
            .collect();

        let mut g = Graph::new(profile);
        g.set_device_traits(DeviceTraits {
            subgroups,
            ..DeviceTraits::of(common::ctx(profile).device())
        });
        let tr = g.input("r", &[h, w, c]);
        let td = g.input("d", &[h, w, c]);
        let sw = fg::single_convs(
            &mut g,
            "single",
            c,
            [&params[0], &params[1], &params[2]],
            [&params[3], &params[4], &params[5]],
        )
        .unwrap();
        let mix = fg::mix_weights(&mut g, "mix", &params[6], &params[7]).unwrap();
        let s = fg::single_conv_outputs(&mut g, tr, td, &sw, "single").unwrap();
        let x = fg::fusion_gate(&mut g, s, mix, tr, td, gate, mode, "gate").unwrap();
        g.mark_output(x);
        let got = run_poisoned(profile, &g, &[(tr, &rm.data), (td, &dm.data)], &[x]).remove(0);
        let layers = cpu::fusion::GateLayers {
            rgb: [convs[0].clone(), convs[1].clone(), convs[2].clone()],
            depth: [convs[3].clone(), convs[4].clone(), convs[5].clone()],
            mix: [convs[6].clone(), convs[7].clone()],
        };
        let (want, _, _) = cpu::fusion::spatial_gating(&rm, &dm, &layers, gate, mode);
        assert_close(
            &got,
            &want.data,
            TOL,
            &format!("{profile} fusion gating {h}x{w}x{c} {gate:?} {mode:?} subgroups={subgroups}"),
        );
    }
}

#[test]
fn head_softmax_sigmoid_mask_and_blend_match_reference() {
    use dcirnet::ops::pixel;
    let profile = KernelProfile::Cpu;
    let mut r = rng(1600);
    let (h, w) = (size(&mut r, 3, 41), size(&mut r, 3, 37));
    let logits = Map::new(h, w, 4, values(&mut r, h * w * 4, 4.0));
    let raw: Vec<f32> = (0..h * w)
        .map(|i| {
            if i % 3 == 0 {
                0.0
            } else {
                r.random_range(0.0..2.0)
            }
        })
        .collect();
    let d0 = values(&mut r, h * w, 1.0);
    let m = values(&mut r, h * w, 1.0);
    let l = values(&mut r, h * w, 1.0);
    let mut g = Graph::new(profile);
    let tl = g.input("logits", &[h, w, 4]);
    let traw = g.input("raw", &[h, w, 1]);
    let td0 = g.input("d0", &[h, w, 1]);
    let tm = g.input("m", &[h, w, 1]);
    let tll = g.input("l", &[h, w, 1]);
    let beta = pixel::softmax_channels(&mut g, tl, 3, "beta").unwrap();
    let phi = pixel::sigmoid_mask(&mut g, tl, 3, traw, pixel::VALID_THRESHOLD, "phi").unwrap();
    let (alpha, out) = pixel::blend(&mut g, tl, [td0, tm, tll], "blend").unwrap();
    for t in [beta, phi, alpha, out] {
        g.mark_output(t);
    }
    let got = run_poisoned(
        profile,
        &g,
        &[
            (tl, &logits.data),
            (traw, &raw),
            (td0, &d0),
            (tm, &m),
            (tll, &l),
        ],
        &[beta, phi, alpha, out],
    );
    let want_beta = cpu::cspn::softmax_channels(&logits, 3);
    assert_close(&got[0], &want_beta, TOL, "channel softmax");
    let want_phi = cpu::cspn::sigmoid_mask(&logits, 3, &raw, pixel::VALID_THRESHOLD);
    assert_close(&got[1], &want_phi, TOL, "sigmoid x valid");
    let (want_alpha, want_out) = cpu::cspn::blend(&logits, &d0, &m, &l);
    assert_close(&got[2], &want_alpha, TOL, "alpha");
    assert_close(&got[3], &want_out, TOL, "alpha-weighted sum");
}

/// Affinity normalisation of three heads (slices of one tensor and a tensor of its own), then
/// T propagation steps with M after T/2 steps, in both profiles (the GPU profile's steps work
/// on 16×16 tiles: the first case's map spans several, with partial tiles at its edges).
#[test]
fn affinity_and_propagation_match_reference_in_both_profiles() {
    use dcirnet::ops::cspn::{self, Head, PropagationInputs};
    for (profile, case, steps) in KernelProfile::ALL
        .into_iter()
        .flat_map(|p| [(p, 0u64, 12usize), (p, 1, 3)])
    {
        let mut r = rng(1700 + case);
        let (lo, hi) = if case == 0 { (17, 45) } else { (5, 15) };
        let (h, w) = (size(&mut r, lo, hi), size(&mut r, lo, hi));
        // Heads 3x3 and 5x5 as channels 0..8 and 8..32 of one 32-channel map, 7x7 alone.
        let a35 = random_map(&mut r, h, w, 32);
        let a7 = random_map(&mut r, h, w, 48);
        let phi_raw: Vec<f32> = (0..h * w * 3).map(|_| r.random_range(0.0..1.0)).collect();
        let raw: Vec<f32> = (0..h * w)
            .map(|i| {
                if i % 4 == 1 {
                    0.0
                } else {
                    r.random_range(0.3..1.5)
                }
            })
            .collect();
        let phi: Vec<f32> = phi_raw
            .iter()
            .enumerate()
            .map(|(i, &p)| if raw[i / 3] > 1e-3 { p } else { 0.0 })
            .collect();
        let beta =
            cpu::cspn::softmax_channels(&Map::new(h, w, 3, values(&mut r, h * w * 3, 2.0)), 3);
        let d0: Vec<f32> = (0..h * w).map(|_| r.random_range(0.5..1.2)).collect();

        let mut g = Graph::new(profile);
        let t35 = g.input("a35", &[h, w, 32]);
        let t7 = g.input("a7", &[h, w, 48]);
        let tphi = g.input("phi", &[h, w, 3]);
        let tbeta = g.input("beta", &[h, w, 3]);
        let td0 = g.input("d0", &[h, w, 1]);
        let traw = g.input("raw", &[h, w, 1]);
        let kern = cspn::affinity(
            &mut g,
            [
                Head {
                    tensor: t35,
                    offset: 0,
                    count: 8,
                },
                Head {
                    tensor: t35,
                    offset: 8,
                    count: 24,
                },
                Head {
                    tensor: t7,
                    offset: 0,
                    count: 48,
                },
            ],
            tphi,
            traw,
            "kernels",
        )
        .unwrap();
        let (mid, last) = cspn::propagate(
            &mut g,
            &PropagationInputs {
                kernels: kern,
                beta: tbeta,
                d0: td0,
            },
            steps,
            "cspn",
        )
        .unwrap();
        for t in [kern.tensor, mid, last] {
            g.mark_output(t);
        }
        let got = run_poisoned(
            profile,
            &g,
            &[
                (t35, &a35.data),
                (t7, &a7.data),
                (tphi, &phi),
                (tbeta, &beta),
                (td0, &d0),
                (traw, &raw),
            ],
            &[kern.tensor, mid, last],
        );
        let k3 = cpu::cspn::affinity(&slice_channels(&a35, 0, 8));
        let k5 = cpu::cspn::affinity(&slice_channels(&a35, 8, 24));
        let k7 = cpu::cspn::affinity(&a7);
        // Each kernel starts a texel (four channels) of its own; the three slots after its k²
        // taps hold φ of its size, the raw depth and 0.
        let ks = [3, 5, 7];
        let off = |j| cspn::Kernels::offset(ks, j);
        let packed = Map::new(h, w, off(3), got[0].clone());
        for (j, want) in [&k3, &k5, &k7].into_iter().enumerate() {
            let taps = ks[j] * ks[j];
            let name = format!("K{}", ks[j]);
            assert_close(
                &slice_channels(&packed, off(j), taps).data,
                &want.data,
                TOL,
                &name,
            );
            assert_eq!(off(j + 1) - off(j) - taps, 3, "{name} tail");
            let tail = slice_channels(&packed, off(j) + taps, 3);
            for (i, t) in tail.data.chunks(3).enumerate() {
                assert_eq!(t, [phi[i * 3 + j], raw[i], 0.0], "{name} tail at pixel {i}");
            }
        }
        let phi_m = Map::new(h, w, 3, phi.clone());
        let beta_m = Map::new(h, w, 3, beta.clone());
        let (want_m, want_l) =
            cpu::cspn::propagate([&k3, &k5, &k7], &phi_m, &beta_m, &d0, &raw, steps);
        assert_close(
            &got[1],
            &want_m,
            TOL,
            &format!("{profile} M after {} of {steps} steps, {h}x{w}", steps / 2),
        );
        assert_close(
            &got[2],
            &want_l,
            TOL,
            &format!("{profile} L after {steps} steps, {h}x{w}"),
        );
    }
}
