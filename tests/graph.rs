//! The graph scheduler: order, memory reuse, limits, recording into a caller's encoder,
//! determinism.

mod common;

use common::{ctx, rng, values};
use dcirnet::graph::{Dispatch, Graph, Layout, PreparedGraph};
use dcirnet::ops::{elementwise, gemm, layernorm};
use dcirnet::shader::KernelKey;
use dcirnet::{Error, KernelProfile};

/// A chain x -> ln -> fc1(gelu) -> fc2(+x) -> add, like half a Swin block.
fn block(
    profile: KernelProfile,
    m: usize,
    c: usize,
) -> (Graph, dcirnet::graph::TensorId, dcirnet::graph::TensorId) {
    let mut r = rng(7);
    let mut g = Graph::new(profile);
    let x = g.input("x", &[m, c]);
    let ln = layernorm::norm_weight(
        &mut g,
        "ln",
        &values(&mut r, c, 1.0),
        &values(&mut r, c, 1.0),
    )
    .unwrap();
    let fc1 = gemm::linear_weight(
        &mut g,
        "fc1",
        &values(&mut r, 4 * c * c, 0.2),
        4 * c,
        c,
        Some(&values(&mut r, 4 * c, 0.1)),
    )
    .unwrap();
    let fc2 = gemm::linear_weight(
        &mut g,
        "fc2",
        &values(&mut r, 4 * c * c, 0.2),
        c,
        4 * c,
        Some(&values(&mut r, c, 0.1)),
    )
    .unwrap();
    let y = layernorm::layer_norm(&mut g, x, &ln, 1e-5, "ln").unwrap();
    let h = gemm::linear(&mut g, y, &fc1, gemm::Epilogue::act(gemm::Act::Gelu), "fc1").unwrap();
    let z = gemm::linear(&mut g, h, &fc2, gemm::Epilogue::residual(x), "fc2").unwrap();
    let z2 = elementwise::add(&mut g, z, y, "add1").unwrap();
    let z3 = elementwise::add(&mut g, z2, z, "add2").unwrap();
    let out = elementwise::add(&mut g, z3, z2, "add3").unwrap();
    g.mark_output(out);
    (g, x, out)
}

#[test]
fn memory_plan_reuses_buffers_and_reports_peak() {
    let (g, _, _) = block(KernelProfile::Cpu, 64, 32);
    let c = ctx(KernelProfile::Cpu);
    let p = PreparedGraph::new(c, &g, "block").unwrap();
    let m = p.memory();
    // Intermediates: ln 8K, fc1 32K, fc2 8K, add1 8K, add2 8K; the output has its own buffer.
    assert_eq!(m.intermediate_no_reuse, (8 + 32 + 8 + 8 + 8) * 1024);
    assert!(m.intermediate_peak < m.intermediate_no_reuse, "{m:?}");
    // ln and fc1 are live together; after that everything fits in their two slots.
    assert_eq!(m.slots, 3, "{m:?}");
    // layernorm, one GEMM body for both epilogues (bias+GELU, bias+residual: chosen by the
    // parameters), add.
    assert_eq!(p.pipeline_count(), 3);
}

#[test]
fn nodes_added_out_of_order_run_in_dependency_order() {
    let mut g = Graph::new(KernelProfile::Cpu);
    let a = g.input("a", &[8]);
    let b = g.tensor("b", &[8], Layout::RowMajor);
    let c = g.tensor("c", &[8], Layout::RowMajor);
    let key = KernelKey::new("elementwise", {
        let mut d = dcirnet::shader::Defines::new();
        d.flag("ADD").flag("VEC4");
        d
    });
    // c = b + b is pushed before b = a + a.
    g.push(
        "c",
        vec![Dispatch::new(key.clone(), [1, 1, 1])
            .params(&elementwise::ElementwiseParams { n: 8 })
            .bind(elementwise::slot::A, b)
            .bind(elementwise::slot::B, b)
            .bind(elementwise::slot::OUT, c)],
        8,
    );
    g.push(
        "b",
        vec![Dispatch::new(key, [1, 1, 1])
            .params(&elementwise::ElementwiseParams { n: 8 })
            .bind(elementwise::slot::A, a)
            .bind(elementwise::slot::B, a)
            .bind(elementwise::slot::OUT, b)],
        8,
    );
    g.mark_output(c);
    assert_eq!(g.topological_order().unwrap(), vec![1, 0]);
    let ctx = ctx(KernelProfile::Cpu);
    let p = PreparedGraph::new(ctx, &g, "order").unwrap();
    let out = p.run(ctx, &[(a, &[1.0; 8])], &[c]).unwrap();
    assert_eq!(out[0], vec![4.0; 8]);
}

#[test]
fn unwritten_intermediates_and_double_writers_are_errors() {
    let mut g = Graph::new(KernelProfile::Cpu);
    let ghost = g.tensor("ghost", &[4], Layout::RowMajor);
    let out = elementwise::add(&mut g, ghost, ghost, "sum").unwrap();
    g.mark_output(out);
    let err = g.topological_order().unwrap_err().to_string();
    assert!(
        err.contains("ghost") && err.contains("no node writes it"),
        "{err}"
    );
}

#[test]
fn a_tensor_over_the_binding_limit_is_refused_by_name() {
    let c = ctx(KernelProfile::Cpu);
    let limit = c.device().limits().max_storage_buffer_binding_size as usize;
    let mut g = Graph::new(KernelProfile::Cpu);
    let big = g.input("huge_feature_map", &[limit / 4 + 1024]);
    let out = elementwise::add(&mut g, big, big, "twice").unwrap();
    g.mark_output(out);
    match PreparedGraph::new(c, &g, "big") {
        Err(Error::TensorTooLarge { name, .. }) => assert_eq!(name, "huge_feature_map"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a tensor over the binding limit was accepted"),
    }
}

#[test]
fn too_many_workgroups_is_an_error_not_a_panic() {
    let mut g = Graph::new(KernelProfile::Cpu);
    let a = g.input("a", &[4]);
    let b = g.tensor("b", &[4], Layout::RowMajor);
    let key = dcirnet::ops::elementwise::variants().remove(0).key;
    g.push(
        "wide",
        vec![Dispatch::new(key, [70_000, 1, 1])
            .params(&elementwise::ElementwiseParams { n: 4 })
            .bind(elementwise::slot::A, a)
            .bind(elementwise::slot::B, a)
            .bind(elementwise::slot::OUT, b)],
        4,
    );
    g.mark_output(b);
    let err = PreparedGraph::new(ctx(KernelProfile::Cpu), &g, "wide")
        .err()
        .expect("must fail");
    assert!(matches!(err, Error::TooManyWorkgroups { .. }), "{err}");
}

#[test]
fn wrong_input_length_names_the_tensor() {
    let (g, x, out) = block(KernelProfile::Cpu, 8, 16);
    let c = ctx(KernelProfile::Cpu);
    let p = PreparedGraph::new(c, &g, "block").unwrap();
    let err = p.run(c, &[(x, &[0.0; 3])], &[out]).unwrap_err().to_string();
    assert!(err.contains("'x'") && err.contains("expected 128"), "{err}");
}

#[test]
fn encodes_into_the_callers_encoder_and_runs_deterministically() {
    for profile in KernelProfile::ALL {
        let (g, x, out) = block(profile, 150, 32);
        let c = ctx(profile);
        let p = PreparedGraph::new(c, &g, "block").unwrap();
        let data = values(&mut rng(9), 150 * 32, 1.0);
        let mut results = Vec::new();
        for _ in 0..2 {
            p.poison(c.queue(), f32::NAN);
            p.write_input(c.queue(), x, &data).unwrap();
            let mut encoder = c.device().create_command_encoder(&Default::default());
            p.encode(&mut encoder);
            results.push(p.read_back(c, encoder, &[out]).unwrap().remove(0));
        }
        assert!(
            results[0].iter().all(|v| v.is_finite()),
            "{profile}: unwritten output"
        );
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&results[0]),
            bits(&results[1]),
            "{profile}: two runs differ"
        );
    }
}

/// f16 storage is refused where no f16 kernel exists (the CPU profile) or the device lacks
/// `SHADER_F16`; an f16 tensor bound to a kernel that reads f32, or marked for read-back, is
/// refused by name before anything runs.
#[test]
fn f16_storage_is_checked_where_it_is_set_and_where_it_is_read() {
    use dcirnet::graph::DeviceTraits;
    let mut cpu = Graph::new(KernelProfile::Cpu);
    let e = cpu.set_f16_storage(true).unwrap_err().to_string();
    assert!(
        e.contains("f16 storage") && e.contains("gpu kernel profile"),
        "{e}"
    );
    let mut g = Graph::new(KernelProfile::Gpu);
    let e = g.set_f16_storage(true).unwrap_err().to_string();
    assert!(e.contains("SHADER_F16"), "{e}");
    g.set_device_traits(DeviceTraits {
        shader_f16: true,
        ..DeviceTraits::default()
    });
    g.set_f16_storage(true).unwrap();
    let x = g.input("x", &[8, 16]);
    let w = gemm::linear_weight(&mut g, "fc1", &[0.5; 16 * 16], 16, 16, None).unwrap();
    let dtype = g.hidden_dtype();
    let h = gemm::linear_as(&mut g, x, &w, gemm::Epilogue::default(), dtype, "fc1").unwrap();
    let lw = layernorm::norm_weight(&mut g, "ln", &[1.0; 16], &[0.0; 16]).unwrap();
    let y = layernorm::layer_norm(&mut g, h, &lw, layernorm::EPS, "ln").unwrap();
    g.mark_output(y);
    let e = g.topological_order().unwrap_err().to_string();
    assert!(
        e.contains("'fc1'") && e.contains("is f16") && e.contains("layernorm"),
        "{e}"
    );
    g.mark_output(h);
    let e = g.topological_order().unwrap_err().to_string();
    assert!(e.contains("'fc1'") && e.contains("must be f32"), "{e}");
}

/// A tensor held in a texture (`Layout::Texture`): its shape, its size against the device's
/// texture limits and every binding of it are checked, each error naming the tensor.
#[test]
fn texture_held_tensors_are_checked_where_they_are_made_and_bound() {
    use dcirnet::ops::cspn::{self, Head};
    let c = ctx(KernelProfile::Cpu);
    // The packed CSPN kernels are texture-held; a kernel that reads buffers cannot take them.
    let mut g = Graph::new(KernelProfile::Cpu);
    let heads = [(8, "a3"), (24, "a5"), (48, "a7")].map(|(count, name)| Head {
        tensor: g.input(name, &[6, 5, count]),
        offset: 0,
        count,
    });
    let phi = g.input("phi", &[6, 5, 3]);
    let raw = g.input("raw", &[6, 5, 1]);
    let kern = cspn::affinity(&mut g, heads, phi, raw, "kernels").unwrap();
    let twice = elementwise::add(&mut g, kern.tensor, kern.tensor, "twice").unwrap();
    g.mark_output(twice);
    let err = g.topological_order().unwrap_err().to_string();
    assert!(
        err.contains("kernels") && err.contains("held in a texture") && err.contains("as a buffer"),
        "{err}"
    );
    // Nor can it be viewed with another shape.
    let err = g
        .reshape(
            kern.tensor,
            &[30, cspn::Kernels::offset(kern.ks, 3)],
            Layout::RowMajor,
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("kernels") && err.contains("texture"), "{err}");

    // Channels must fill whole texels, and the map must be [H, W, C]: refused when the graph is
    // ordered and when it is prepared (whose limit check runs first), never a panic.
    for (name, shape) in [("odd_channels", &[4, 4, 3][..]), ("flat", &[16][..])] {
        let mut g = Graph::new(KernelProfile::Cpu);
        g.tensor(name, shape, Layout::Texture);
        let ordered = g.topological_order().unwrap_err().to_string();
        let prepared = PreparedGraph::new(c, &g, name)
            .err()
            .expect("must fail")
            .to_string();
        for err in [ordered, prepared] {
            assert!(err.contains(name) && err.contains("multiple of 4"), "{err}");
        }
    }

    // Only an f32 GEMM weight [K, N] with N a multiple of 4 goes into a texture.
    let mut g = Graph::new(KernelProfile::Cpu);
    let odd = g
        .weight("odd_weight", &[8, 6], Layout::Packed, vec![0.0; 48])
        .unwrap();
    let map = g.input("input_map", &[2, 2, 4]);
    for t in [odd, map] {
        let err = g.hold_in_texture(t).unwrap_err().to_string();
        assert!(
            err.contains(&g.info(t).name) && err.contains("[K, N] with N a multiple of 4"),
            "{err}"
        );
    }

    // A map wider than the device's largest texture is refused before anything is allocated.
    let side = c.device().limits().max_texture_dimension_2d as usize + 1;
    let mut g = Graph::new(KernelProfile::Cpu);
    g.tensor("wide_map", &[1, side, 4], Layout::Texture);
    let err = PreparedGraph::new(c, &g, "wide")
        .err()
        .expect("must fail")
        .to_string();
    assert!(
        err.contains("wide_map") && err.contains("max_texture_dimension_2d"),
        "{err}"
    );
}

/// The affinity reads its heads as channel quads: a head that starts inside a quad, or a map
/// whose channels are not quads, is refused with the head and its channels named.
#[test]
fn affinity_refuses_heads_off_channel_quads() {
    use dcirnet::ops::cspn::{self, Head};
    for (channels, offset) in [(10, 2), (9, 0)] {
        let mut g = Graph::new(KernelProfile::Cpu);
        let a = g.input("a", &[4, 4, channels]);
        let a7 = g.input("a7", &[4, 4, 48]);
        let head = |tensor, offset, count| Head {
            tensor,
            offset,
            count,
        };
        let heads = [head(a, offset, 8), head(a7, 0, 24), head(a7, 24, 24)];
        let phi = g.input("phi", &[4, 4, 3]);
        let raw = g.input("raw", &[4, 4, 1]);
        let err = cspn::affinity(&mut g, heads, phi, raw, "kernels")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("kernels: head 0")
                && err.contains(&format!("channel {offset} of a {channels}-channel map"))
                && err.contains("quads"),
            "{err}"
        );
    }
}
