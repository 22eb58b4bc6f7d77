//! The `headless_render` example's own path (its `render` module), run on a golden frame: the depth
//! that dcirnet wrote into the renderer's texture equals the command line's blocking path bit
//! for bit, and the PNG shows the colour map and the point cloud. Also: a device with too-small
//! limits is refused with a clear error.

mod common;

#[path = "../examples/headless_render/render/mod.rs"]
#[allow(dead_code)]
mod render;

use common::{ctx, golden};
use dcirnet::io::depth::{write_depth_exr, DepthMap};
use dcirnet::io::image::{read_rgb, write_rgb_png, RgbImage};
use dcirnet::io::preview::{shared_range, turbo, PREVIEW_T_MIN};
use dcirnet::{wgpu, CompleterOptions, DcirNet, DepthCompleter, KernelProfile};
use std::collections::HashSet;
use std::path::PathBuf;

fn differing_bits(a: &[f32], b: &[f32]) -> usize {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count()
}

/// The golden 126×224 frame written as the files a user would pass.
fn golden_files(dir: &std::path::Path) -> (PathBuf, PathBuf, RgbImage, DepthMap) {
    let (h, w) = (126u32, 224u32);
    let gold = golden::at(h as usize, w as usize);
    let (rgb, depth) = golden::frame(&gold);
    let rgb = RgbImage::new(w, h, rgb).unwrap();
    let raw = DepthMap::new(w, h, depth).unwrap();
    let (rgb_path, depth_path) = (dir.join("rgb.png"), dir.join("depth.exr"));
    write_rgb_png(&rgb_path, &rgb, &[]).unwrap();
    write_depth_exr(&depth_path, &raw, &[]).unwrap();
    (rgb_path, depth_path, rgb, raw)
}

#[test]
fn example_path_gives_the_cli_depth_and_draws_both_halves() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb_path, depth_path, rgb, raw) = golden_files(dir.path());
    let weights =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/tiny_weights.safetensors");
    let output = dir.path().join("frame.png");
    let run = render::run(&render::Args {
        rgb: rgb_path.clone(),
        depth: depth_path,
        weights: weights.clone(),
        camera: render::Camera::DredsSim,
        output: output.clone(),
        size: None,
    })
    .unwrap();
    assert_eq!(run.scene.rgb, rgb);
    assert_eq!(differing_bits(&run.scene.raw.metres, &raw.metres), 0);

    // The embedded depth, read back from the renderer's texture, against the blocking helper on
    // the same completer, and against the command line's own setup (its context, its completer).
    let embedded = &run.rendered.depth;
    assert_eq!(embedded.size(), (224, 126));
    let same_device = run
        .completer
        .complete(&rgb.data, &raw.metres)
        .unwrap()
        .depth;
    assert_eq!(differing_bits(&embedded.metres, &same_device), 0);
    let net = DcirNet::open(&weights).unwrap();
    let cli = DepthCompleter::new(
        ctx(KernelProfile::Cpu),
        &net,
        &CompleterOptions::new(126, 224),
    )
    .unwrap()
    .complete(&rgb.data, &raw.metres)
    .unwrap()
    .depth;
    assert_eq!(
        differing_bits(&embedded.metres, &cli),
        0,
        "the embedded path differs from the CLI path"
    );
    assert!(cli.iter().all(|d| d.is_finite() && *d > 0.0));

    // The PNG on disk is the rendered image: two 224×126 halves.
    let png = read_rgb(&output).unwrap();
    assert_eq!(png, run.rendered.image);
    assert_eq!(png.size(), (448, 126));

    // Left: every pixel is the colour-map entry of its completed depth over the raw depth's
    // range (±1 entry: the GPU and this check round t separately), so colour follows depth.
    let (lo, hi) = shared_range(&[&raw]).unwrap();
    let mut left = HashSet::new();
    for y in 0..126 {
        for x in 0..224 {
            let d = embedded.get(x, y);
            let t = PREVIEW_T_MIN + (1.0 - PREVIEW_T_MIN) * ((d - lo) / (hi - lo)).clamp(0.0, 1.0);
            let k = (t * 255.0).round() as i32;
            let got = png.pixel(x, y);
            assert!(
                (k - 1..=k + 1).any(|j| turbo(j.clamp(0, 255) as f32 / 255.0) == got),
                "colour map at ({x}, {y}): depth {d} should be Turbo entry {k}, got {got:?}"
            );
            left.insert(got);
        }
    }
    assert!(
        left.len() >= 100,
        "only {} colours in the colour map",
        left.len()
    );

    // Right: points coloured by the RGB frame over the background, covering a sane share.
    let frame_colours: HashSet<[u8; 3]> = rgb
        .data
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    let mut right = HashSet::new();
    let mut covered = 0usize;
    for y in 0..126 {
        for x in 224..448 {
            let c = png.pixel(x, y);
            if c == render::BACKGROUND {
                continue;
            }
            assert!(
                frame_colours.contains(&c),
                "point colour {c:?} at ({x}, {y}) is not from the frame"
            );
            covered += 1;
            right.insert(c);
        }
    }
    let share = covered as f64 / (224.0 * 126.0);
    assert!(
        (0.15..=0.95).contains(&share),
        "the point cloud covers {:.1} % of its half",
        100.0 * share
    );
    assert!(
        right.len() >= 2000,
        "only {} colours in the point cloud",
        right.len()
    );

    // A frame of another size than the completer's is refused, not drawn.
    let renderer = render::Renderer::new(&run.gpu).unwrap();
    let small = render::Scene {
        rgb: RgbImage::new(2, 2, vec![0; 12]).unwrap(),
        raw: DepthMap::new(2, 2, vec![1.0; 4]).unwrap(),
        intrinsics: run.scene.intrinsics.scaled_to(2, 2),
    };
    let e = renderer
        .render(
            &run.gpu,
            &run.completer,
            &small,
            &render::RenderOptions::for_frame(2, 2),
        )
        .err()
        .expect("a 2x2 frame on a 224x126 completer");
    assert!(
        e.to_string().contains("the completer's frame 224x126"),
        "{e}"
    );
}

#[test]
fn a_device_with_too_small_limits_is_refused_by_name() {
    let adapter = render::adapter().unwrap();
    let ok = render::headless().unwrap();
    DepthCompleter::check_device(&ok.device).unwrap();

    let small = wgpu::Limits {
        max_storage_buffers_per_shader_stage: 4,
        ..DepthCompleter::required_limits()
    };
    let gpu = render::request_device(&adapter, wgpu::Features::empty(), small).unwrap();
    let want =
        "the GPU device lacks what dcirnet needs: max_storage_buffers_per_shader_stage 4 < 8";
    let e = DepthCompleter::check_device(&gpu.device).unwrap_err();
    assert_eq!(e.to_string(), want);
    let net = DcirNet::from_store(golden::weights()).unwrap();
    let e = DepthCompleter::from_device(
        &gpu.device,
        &gpu.queue,
        Some(gpu.adapter.clone()),
        &net,
        &CompleterOptions::new(8, 8),
    )
    .err()
    .expect("a device with 4 storage buffers per stage");
    assert_eq!(e.to_string(), want);
}
