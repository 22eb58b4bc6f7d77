//! The generated tree against the TransCG reader, determinism, and the sensor model's effect.

use super::*;
use dcirnet::eval::datasets::{TransCgDataset, TransCgOptions};
use dcirnet::io::depth::read_depth_png_units;
use dcirnet::io::image::read_gray_png;

fn options(out: &Path, train: usize, test: usize, seed: u64) -> Options {
    Options {
        out: out.to_path_buf(),
        train,
        test,
        seed,
        width: 64,
        height: 48,
        overwrite: false,
        threads: 0,
    }
}

/// Every file under `dir` with its bytes, by relative path, sorted.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let bytes = std::fs::read(&p).unwrap();
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), bytes));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_transcg_reader_opens_the_tree() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("synth");
    let stats = generate(&options(&root, 2, 2, 1)).unwrap();
    assert_eq!(stats.frames, 4);
    let opts = TransCgOptions {
        size: (64, 48),
        ..Default::default()
    };
    let test = TransCgDataset::open(&root, Split::Test, &opts).unwrap();
    assert_eq!(test.len(), 2);
    assert_eq!(test.frames()[1].id(), "scene2/1/D435");
    let train = TransCgDataset::open(&root, Split::Train, &opts).unwrap();
    assert_eq!(train.frames()[0].id(), "scene1/0/D435");
    let s = test.load(0).unwrap();
    assert_eq!(s.raw.size(), (64, 48));
    assert!(
        s.mask.iter().any(|&m| m),
        "no transparent pixel in the mask"
    );
    assert!(s.gt.valid_count() > 64 * 48 / 2 && s.raw.valid_count() > 64 * 48 / 3);
    // The reader's scaled intrinsics are the render camera's.
    let k = s.intrinsics;
    assert!(
        (k.fx - 0.72 * 64.0).abs() < 1e-3 && (k.fy - k.fx).abs() < 1e-3,
        "{k:?}"
    );
    assert!(
        (k.cx - 31.5).abs() < 1e-3 && (k.cy - 23.5).abs() < 1e-3,
        "{k:?}"
    );
    // Writing again into the same directory needs --overwrite.
    let e = generate(&options(&root, 2, 2, 1)).unwrap_err();
    assert!(e.contains("not empty (pass --overwrite"), "{e}");
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, c] = ["a", "b", "c"].map(|n| dir.path().join(n));
    generate(&options(&a, 3, 1, 7)).unwrap();
    let one_thread = Options {
        threads: 1,
        ..options(&b, 3, 1, 7)
    };
    generate(&one_thread).unwrap();
    generate(&options(&c, 3, 1, 8)).unwrap();
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    // metadata.json, two intrinsics, two scene metadata files, 4 frames of 5 maps.
    assert_eq!(fa.len(), 1 + 2 + 2 + 4 * 5);
    assert!(fa == fb, "the same seed gave different files");
    let names = |v: &[(PathBuf, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fa), names(&fc));
    for (x, y) in fa.iter().zip(&fc) {
        if x.0.to_string_lossy().contains(".png") {
            assert_ne!(x.1, y.1, "{} is the same for seeds 7 and 8", x.0.display());
        }
    }
    // The train frames do not depend on how many test frames there are.
    let d = dir.path().join("d");
    generate(&options(&d, 3, 0, 7)).unwrap();
    let p = Path::new("scene1/2/depth1.png");
    assert_eq!(
        std::fs::read(a.join(p)).unwrap(),
        std::fs::read(d.join(p)).unwrap()
    );
}

#[test]
fn masks_ground_truth_and_raw_depth_behave_like_transcg() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("synth");
    generate(&options(&root, 10, 10, 3)).unwrap();
    let (mut glass, mut glass_broken, mut opaque, mut opaque_close) = (0, 0, 0, 0);
    for scene in 1..=2 {
        for p in 0..PERSPECTIVES {
            let d = root.join(format!("scene{scene}/{p}"));
            let (_, _, raw) = read_depth_png_units(&d.join("depth1.png")).unwrap();
            let (_, _, gt) = read_depth_png_units(&d.join("depth1-gt.png")).unwrap();
            let (_, _, mask) = read_gray_png(&d.join("depth1-gt-mask.png")).unwrap();
            let (_, _, material) = read_gray_png(&d.join("material1.png")).unwrap();
            assert!(mask.contains(&255), "scene{scene}/{p}: empty mask");
            for i in 0..gt.len() {
                assert_eq!(
                    mask[i] == 255,
                    material[i] == 2,
                    "scene{scene}/{p} pixel {i}"
                );
                assert!((mask[i] == 0 || mask[i] == 255) && material[i] <= 3);
                assert!(gt[i] == 0 || (300..=1500).contains(&gt[i]), "GT {}", gt[i]);
                assert!(
                    raw[i] == 0 || (300..=1500).contains(&raw[i]),
                    "raw {}",
                    raw[i]
                );
                if gt[i] == 0 {
                    continue;
                }
                let err = (raw[i] as i32 - gt[i] as i32).abs();
                if material[i] == 2 {
                    glass += 1;
                    glass_broken += (raw[i] == 0 || err > 10) as usize;
                } else if material[i] != 3 {
                    opaque += 1;
                    opaque_close += (raw[i] != 0 && err <= 5) as usize;
                }
            }
        }
    }
    let broken = glass_broken as f64 / glass as f64;
    let close = opaque_close as f64 / opaque as f64;
    assert!(
        broken > 0.6,
        "only {broken:.2} of transparent pixels differ from GT"
    );
    assert!(
        close > 0.8,
        "only {close:.2} of diffuse pixels are within 5 mm"
    );
}

#[test]
fn the_sample_is_a_cluttered_scene_with_glass() {
    let (f, cam) = sample_frame().unwrap();
    assert_eq!((cam.width, cam.height), (320, 240));
    let glass = f
        .material
        .iter()
        .filter(|&&m| m == CODE_TRANSPARENT)
        .count();
    assert!(glass > 1200, "{glass} transparent pixels");
    let dir = tempfile::tempdir().unwrap();
    write_sample(dir.path(), Some(&dir.path().join("panels.png"))).unwrap();
    assert!(dir.path().join("panels.png").is_file());
    let k = dcirnet::io::intrinsics::Intrinsics::read_json(&dir.path().join("intrinsics.json"))
        .unwrap();
    assert_eq!((k.width, k.height), (320, 240));
    assert!((k.fx - 230.4).abs() < 1e-3 && k.fx == k.fy, "{k:?}");
    let (w, h, _) = read_depth_png_units(&dir.path().join("depth.png")).unwrap();
    assert_eq!((w, h), (320, 240));
}
