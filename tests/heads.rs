//! The kernels of the fusion module, the UPerNet decoder and the CSPN++ refinement against their
//! CPU oracles (f64), on random shapes (odd sizes and channel counts that are multiples of no
//! tile included) and random values, in both kernel profiles where the kernel has two designs,
//! with every intermediate and output poisoned (NaN) before the run.
//!
//! Metric: max |gpu − ref| / max(max |ref|, 1e-30) <= 1e-5.

mod common;

use common::{assert_close, ctx, rng, size, values};
use dcirnet::cpu::conv::{Conv, Map};
use dcirnet::graph::{Graph, PreparedGraph, TensorId};
use dcirnet::ops::conv::{self, BatchNorm, ConvInput, ConvParams, ConvSpec, Segment};
use dcirnet::ops::gemm::Act;
use dcirnet::{cpu, KernelProfile};
use rand::rngs::SmallRng;
use rand::Rng;

const TOL: f64 = 1e-5;

/// Prepares `g`, poisons it, runs it and reads back `outs`.
fn run(
    profile: KernelProfile,
    g: &Graph,
    inputs: &[(TensorId, &[f32])],
    outs: &[TensorId],
) -> Vec<Vec<f32>> {
    let c = ctx(profile);
    let prepared = PreparedGraph::new(c, g, "test").expect("prepare");
    prepared.poison(c.queue(), f32::NAN);
    prepared.run(c, inputs, outs).expect("run")
}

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
    bias: bool,
    bn: bool,
    act: Act,
    residual: bool,
}

fn check_conv(profile: KernelProfile, case: &ConvCase, salt: u64) {
    let mut r = rng(salt);
    let ConvCase {
        h,
        w,
        cin,
        cout,
        k,
        stride,
        ..
    } = *case;
    let pad = k / 2;
    let x = random_map(&mut r, h, w, cin);
    let scale = 1.0 / ((cin * k * k) as f32).sqrt();
    let weight = values(&mut r, cout * cin * k * k, scale);
    let bias = values(&mut r, cout, 0.5);
    let bn = random_bn(&mut r, cout);
    let oh = (h + 2 * pad - k) / stride + 1;
    let ow = (w + 2 * pad - k) / stride + 1;
    let res = values(&mut r, oh * ow * cout, 1.0);

    let mut g = Graph::new(profile);
    let tx = g.input("x", &[h, w, cin]);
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
    let out = conv::conv2d(&mut g, tx, &cw, spec, "conv").unwrap();
    assert_eq!(g.shape(out), [oh, ow, cout]);
    g.mark_output(out);
    let mut inputs: Vec<(TensorId, &[f32])> = vec![(tx, &x.data)];
    if case.residual {
        inputs.push((tr, &res));
    }
    let got = run(profile, &g, &inputs, &[out]).remove(0);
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
            "{profile} conv {h}x{w} {cin}->{cout} k={k} s={stride} bias={} bn={} act={:?} res={}",
            case.bias, case.bn, case.act, case.residual
        ),
    );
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

/// A conv over [x0, resize(x1), resize(x2 channels 4..8), resize(x3)] read through the
/// multi-input A-read, against resize + concat + conv on the CPU.
#[test]
fn conv2d_over_resized_inputs_matches_reference_in_both_profiles() {
    for profile in KernelProfile::ALL {
        let mut r = rng(1200 + profile as u64);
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
        let cout = 4 * size(&mut r, 2, 10);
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
        let cw = conv::conv_weight_from(&mut g, "cat", &p, &segs).unwrap();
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
        let got = run(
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
        let want = cpu::conv::conv2d(
            &cat,
            &Conv {
                weight: &weight,
                shape: (cout, cin, 3, 3),
                bias: Some(&bias),
                bn: Some(&bn),
                stride: 1,
                pad: 1,
                act: Act::Relu,
            },
            None,
        );
        assert_close(
            &got,
            &want.data,
            TOL,
            &format!("{profile} conv over resized inputs grid {gh}x{gw} cout={cout}"),
        );
    }
}
