//! `cargo xtask synth`: a deterministic generator of synthetic tabletop RGB-D frames with
//! transparent, specular and diffuse objects, written in the TransCG layout
//! (docs/design.md#transcg) that `dcirnet::eval::datasets::TransCgDataset` reads.
//!
//! ```text
//! cargo xtask synth --out DIR [--train N] [--test M] [--seed S] [--size WxH] [--overwrite] [--threads T]
//! cargo xtask synth --sample DIR [--preview PNG]
//! cargo xtask synth --preview PNG [--seed S] [--frames N]
//! ```
//!
//! Defaults: 1600 train and 200 test frames, seed 1, 320x240. Frames come in scenes of
//! [`PERSPECTIVES`] perspectives (the same objects from different camera poses); train and
//! test scenes are disjoint. The tree:
//!
//! - `DIR/metadata.json`: `total_scenes`, `perspective_num`, `train`/`test` scene ids,
//!   `train_samples`/`test_samples`.
//! - `DIR/scene{k}/metadata.json`: `type` (`cluttered` with 5 or more objects, else
//!   `isolated`), `split`, `D435_valid_perspective_list`, an empty
//!   `L515_valid_perspective_list`.
//! - `DIR/scene{k}/{p}/rgb1.png` (8-bit sRGB), `depth1.png` (raw sensor depth, uint16, 1000 per
//!   metre, 0 = missing), `depth1-gt.png` (true depth of the first surface, uint16 mm, 0 outside
//!   [0.3, 1.5] m or where nothing is), `depth1-gt-mask.png` (255 on transparent objects).
//! - **Addition to TransCG:** `DIR/scene{k}/{p}/material1.png`, 8-bit: 0 table, wall or
//!   nothing, 1 diffuse, 2 transparent, 3 specular object.
//! - `DIR/camera_intrinsics/1-camIntrinsics-D435.npy`: 3×3 float32 K for 1280×720 (TransCG's
//!   convention: the reader scales it by W/1280 and H/720, giving the render camera exactly);
//!   the same K as `2-camIntrinsics-L515.npy`, since the reader loads both cameras.
//!
//! Every frame is seeded from `(seed, split, scene, perspective)`, so the output is
//! byte-identical for a seed whatever the thread count. `--sample DIR` writes one fixed
//! 320×240 frame (`rgb.png`, `depth.png`, `depth-gt.png`, `depth-gt-mask.png`, and
//! `intrinsics.json` in the form `dcirnet complete --intrinsics` reads). `--preview PNG` draws,
//! for a look at the data, one frame of each of the first N test scenes as a row of RGB, raw
//! depth, GT depth (Turbo over [0.3, 1.5] m, holes black) and materials.

mod frame;
mod geometry;
mod scene;
mod sensor;
mod shade;
mod texture;

use dcirnet::eval::datasets::Split;
use dcirnet::io::atomic::write_atomic;
use dcirnet::io::depth::write_png_u16;
use dcirnet::io::image::{write_gray_png, write_rgb_png, RgbImage};
use dcirnet::io::intrinsics::TRANSCG_RESOLUTION;
use dcirnet::io::npy::write_npy_f32;
use frame::Frame;
use rand::rngs::SmallRng;
use rand::SeedableRng;
use scene::{Camera, Scene, Shape, CODE_TRANSPARENT};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Perspectives per scene.
pub const PERSPECTIVES: usize = 10;

/// The seed of `--sample`.
const SAMPLE_SEED: u64 = 20_250_611;
/// The pixels each of the sample's (at least two) transparent objects must cover.
const SAMPLE_MIN_PIXELS: usize = 1500;

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    pub out: PathBuf,
    pub train: usize,
    pub test: usize,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    /// Write into a non-empty `out`.
    pub overwrite: bool,
    /// Worker threads (0: one per core); the output does not depend on it.
    pub threads: usize,
}

/// One scene of the tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct SceneId {
    split: Split,
    /// Index within the split (what seeds it).
    index: u64,
    /// `k` of `scene{k}` (1-based over both splits).
    number: u64,
    /// Its perspectives `0..perspectives`.
    perspectives: usize,
}

/// SplitMix64 of `a` combined with `b`: well-mixed, independent streams per key.
fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(0x6a09_e667_f3bc_c909);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn scene_key(seed: u64, split: Split, index: u64) -> u64 {
    let stream = match split {
        Split::Train => 1,
        Split::Test => 2,
    };
    mix(mix(seed, stream), index)
}

/// The scene and the camera of one perspective (`width×height`).
fn view(key: u64, perspective: usize, width: u32, height: u32) -> (Scene, Camera, SmallRng) {
    let scene = scene::random_scene(&mut SmallRng::seed_from_u64(key));
    let mut rng = SmallRng::seed_from_u64(mix(key, 1000 + perspective as u64));
    let cam = scene::random_camera(&scene, &mut rng, width, height);
    (scene, cam, rng)
}

fn render_view(key: u64, perspective: usize, width: u32, height: u32) -> (Scene, Frame) {
    let (scene, cam, mut rng) = view(key, perspective, width, height);
    let f = frame::render(&scene, &cam, &mut rng);
    (scene, f)
}

/// The scenes of `n` frames of a split, numbered from `first`.
fn plan(split: Split, n: usize, first: u64) -> Vec<SceneId> {
    (0..n.div_ceil(PERSPECTIVES))
        .map(|s| SceneId {
            split,
            index: s as u64,
            number: first + s as u64,
            perspectives: PERSPECTIVES.min(n - s * PERSPECTIVES),
        })
        .collect()
}

fn err(e: dcirnet::Error) -> String {
    e.to_string()
}

fn write_text(path: &Path, text: &str) -> Result<(), String> {
    write_atomic(path, &[], |w| {
        w.write_all(text.as_bytes())?;
        Ok(())
    })
    .map_err(err)
}

fn id_list(ids: impl Iterator<Item = u64>) -> String {
    let v: Vec<String> = ids.map(|i| i.to_string()).collect();
    format!("[{}]", v.join(", "))
}

/// Depths in metres as uint16 millimetres (0 stays 0).
fn millimetres(d: &[f32]) -> Vec<u16> {
    d.iter()
        .map(|&z| (z * 1000.0).round().clamp(0.0, 65535.0) as u16)
        .collect()
}

/// The ground truth as written: 0 outside TransCG's window.
fn gt_millimetres(f: &Frame) -> Vec<u16> {
    let range = dcirnet::io::input::DepthRange::TRANSCG;
    let clipped: Vec<f32> =
        f.gt.iter()
            .map(|&z| if range.contains(z) { z } else { 0.0 })
            .collect();
    millimetres(&clipped)
}

fn mask(f: &Frame) -> Vec<u8> {
    f.material
        .iter()
        .map(|&m| if m == CODE_TRANSPARENT { 255 } else { 0 })
        .collect()
}

/// Writes the four TransCG maps of `f` into `dir`: RGB, raw depth, GT depth (uint16 mm) and
/// the transparent mask, under the four `names`.
fn write_maps(dir: &Path, names: [&str; 4], f: &Frame) -> Result<(), String> {
    let (w, h) = (f.width, f.height);
    let rgb = RgbImage::new(w, h, f.rgb.clone()).map_err(err)?;
    write_rgb_png(&dir.join(names[0]), &rgb, &[]).map_err(err)?;
    write_png_u16(&dir.join(names[1]), w, h, &millimetres(&f.raw), &[]).map_err(err)?;
    write_png_u16(&dir.join(names[2]), w, h, &gt_millimetres(f), &[]).map_err(err)?;
    write_gray_png(&dir.join(names[3]), w, h, &mask(f), &[]).map_err(err)
}

/// Pixel counts of generated frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    pub frames: usize,
    pub pixels: usize,
    /// Transparent pixels with valid ground truth.
    pub transparent: usize,
    /// … whose raw depth is 0.
    pub transparent_zero: usize,
    /// … whose raw depth is within 1 cm of the ground truth.
    pub transparent_correct: usize,
    /// Diffuse-object, table and wall pixels with valid ground truth.
    pub opaque: usize,
    /// … whose raw depth is within 5 mm of the ground truth.
    pub opaque_correct: usize,
    /// … whose raw depth is 0.
    pub opaque_zero: usize,
}

impl Stats {
    /// The counts of one frame (as written: ground truth clipped, depths quantised).
    pub fn of(f: &Frame) -> Stats {
        let gt = gt_millimetres(f);
        let raw = millimetres(&f.raw);
        let mut s = Stats {
            frames: 1,
            pixels: gt.len(),
            ..Default::default()
        };
        for i in 0..gt.len() {
            if gt[i] == 0 {
                continue;
            }
            let err = (raw[i] as i32 - gt[i] as i32).abs();
            match f.material[i] {
                CODE_TRANSPARENT => {
                    s.transparent += 1;
                    s.transparent_zero += (raw[i] == 0) as usize;
                    s.transparent_correct += (raw[i] != 0 && err <= 10) as usize;
                }
                scene::CODE_SPECULAR => {}
                _ => {
                    s.opaque += 1;
                    s.opaque_zero += (raw[i] == 0) as usize;
                    s.opaque_correct += (raw[i] != 0 && err <= 5) as usize;
                }
            }
        }
        s
    }

    fn add(&mut self, o: &Stats) {
        self.frames += o.frames;
        self.pixels += o.pixels;
        self.transparent += o.transparent;
        self.transparent_zero += o.transparent_zero;
        self.transparent_correct += o.transparent_correct;
        self.opaque += o.opaque;
        self.opaque_correct += o.opaque_correct;
        self.opaque_zero += o.opaque_zero;
    }

    /// A one-paragraph summary.
    pub fn summary(&self) -> String {
        let pct = |a: usize, b: usize| 100.0 * a as f64 / b.max(1) as f64;
        let t = self.transparent;
        format!(
            "{} frames; transparent pixels {:.1}% of all; of them raw 0: {:.1}%, wrong (>1 cm off): {:.1}%, \
             correct (within 1 cm): {:.1}%; diffuse/table/wall pixels within 5 mm: {:.1}% (holes {:.1}%)",
            self.frames,
            pct(t, self.pixels),
            pct(self.transparent_zero, t),
            pct(t - self.transparent_zero - self.transparent_correct, t),
            pct(self.transparent_correct, t),
            pct(self.opaque_correct, self.opaque),
            pct(self.opaque_zero, self.opaque),
        )
    }
}

/// Runs `job(i)` for `i` in `0..n` on every core; the results in order.
fn parallel<T: Send>(
    n: usize,
    threads: usize,
    job: impl Fn(usize) -> Result<T, String> + Sync,
) -> Result<Vec<T>, String> {
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |t| t.get()),
        t => t,
    }
    .min(n.max(1));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<T, String>>>> = Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = job(i);
                let failed = r.is_err();
                results.lock().expect("no panics while holding the lock")[i] = Some(r);
                if failed {
                    next.store(n, Ordering::Relaxed);
                }
            });
        }
    });
    let results = results.into_inner().expect("threads joined");
    results
        .into_iter()
        .take_while(Option::is_some)
        .map(|r| r.expect("taken while some"))
        .collect::<Result<Vec<T>, String>>()
        .and_then(|v| {
            if v.len() == n {
                Ok(v)
            } else {
                Err("a frame was not generated".into())
            }
        })
}

/// The camera matrix TransCG would store for our camera: K at 1280×720.
fn transcg_matrix(width: u32, height: u32) -> [f32; 9] {
    let (fx, fy, cx, cy) = scene::pinhole(width, height);
    let sx = TRANSCG_RESOLUTION.0 as f32 / width as f32;
    let sy = TRANSCG_RESOLUTION.1 as f32 / height as f32;
    [fx * sx, 0.0, cx * sx, 0.0, fy * sy, cy * sy, 0.0, 0.0, 1.0]
}

/// Generates the whole tree; returns the counts.
pub fn generate(o: &Options) -> Result<Stats, String> {
    if o.width < 8 || o.height < 8 {
        return Err(format!(
            "size {}x{} is too small (8x8 at least)",
            o.width, o.height
        ));
    }
    if o.out.is_file() {
        return Err(format!("{}: is a file, not a directory", o.out.display()));
    }
    let non_empty = std::fs::read_dir(&o.out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !o.overwrite {
        return Err(format!(
            "{}: not empty (pass --overwrite to write into it)",
            o.out.display()
        ));
    }
    let mkdir = |p: &Path| {
        std::fs::create_dir_all(p).map_err(|e| format!("{}: cannot create: {e}", p.display()))
    };
    let train = plan(Split::Train, o.train, 1);
    let test = plan(Split::Test, o.test, 1 + train.len() as u64);
    let scenes: Vec<SceneId> = train.iter().chain(&test).copied().collect();
    let k_dir = o.out.join("camera_intrinsics");
    mkdir(&k_dir)?;
    let k = transcg_matrix(o.width, o.height);
    for name in ["1-camIntrinsics-D435.npy", "2-camIntrinsics-L515.npy"] {
        write_npy_f32(&k_dir.join(name), &[3, 3], &k, &[]).map_err(err)?;
    }
    write_text(
        &o.out.join("metadata.json"),
        &format!(
            "{{\"total_scenes\": {}, \"perspective_num\": {PERSPECTIVES}, \"train\": {}, \"test\": {}, \
             \"train_samples\": {}, \"test_samples\": {}}}\n",
            scenes.len(),
            id_list(train.iter().map(|s| s.number)),
            id_list(test.iter().map(|s| s.number)),
            o.train,
            o.test
        ),
    )?;
    let frames: Vec<(SceneId, usize)> = scenes
        .iter()
        .flat_map(|s| (0..s.perspectives).map(move |p| (*s, p)))
        .collect();
    let stats = parallel(frames.len(), o.threads, |i| {
        let (s, p) = frames[i];
        let key = scene_key(o.seed, s.split, s.index);
        let (scene, f) = render_view(key, p, o.width, o.height);
        let scene_dir = o.out.join(format!("scene{}", s.number));
        if p == 0 {
            mkdir(&scene_dir)?;
            let kind = if scene.items().count() >= 5 {
                "cluttered"
            } else {
                "isolated"
            };
            write_text(
                &scene_dir.join("metadata.json"),
                &format!(
                    "{{\"type\": \"{kind}\", \"split\": \"{}\", \"D435_valid_perspective_list\": {}, \
                     \"L515_valid_perspective_list\": []}}\n",
                    s.split.key(),
                    id_list(0..s.perspectives as u64)
                ),
            )?;
        }
        let dir = scene_dir.join(p.to_string());
        mkdir(&dir)?;
        let names = [
            "rgb1.png",
            "depth1.png",
            "depth1-gt.png",
            "depth1-gt-mask.png",
        ];
        write_maps(&dir, names, &f)?;
        write_gray_png(
            &dir.join("material1.png"),
            f.width,
            f.height,
            &f.material,
            &[],
        )
        .map_err(err)?;
        Ok(Stats::of(&f))
    })?;
    let mut total = Stats::default();
    for s in &stats {
        total.add(s);
    }
    Ok(total)
}

/// The `--sample` frame: the first view of the sample seed's scenes that is cluttered and shows
/// at least two transparent objects (one of them a cup or a bottle) well.
fn sample_frame() -> Result<(Frame, Camera), String> {
    let (w, h) = (320, 240);
    for index in 0..1000 {
        let key = scene_key(SAMPLE_SEED, Split::Test, index);
        let (scene, cam, mut rng) = view(key, 0, w, h);
        let items: Vec<&scene::Object> = scene.items().collect();
        let glass = |o: &scene::Object| o.code() == CODE_TRANSPARENT;
        let vessel = items
            .iter()
            .any(|o| glass(o) && matches!(o.shape, Shape::Cup | Shape::Bottle));
        if items.len() < 5 || items.iter().filter(|o| glass(o)).count() < 2 || !vessel {
            continue;
        }
        let f = frame::render(&scene, &cam, &mut rng);
        // Each visible transparent object by its pixel count.
        let mut counts = vec![0usize; scene.objects.len()];
        for (&o, &m) in f.object.iter().zip(&f.material) {
            if m == CODE_TRANSPARENT {
                counts[o as usize] += 1;
            }
        }
        let shown = counts.iter().filter(|&&c| c >= SAMPLE_MIN_PIXELS).count();
        let vessel_shown = scene.objects.iter().zip(&counts).any(|(o, &c)| {
            c >= SAMPLE_MIN_PIXELS
                && o.code() == CODE_TRANSPARENT
                && matches!(o.shape, Shape::Cup | Shape::Bottle)
        });
        if shown >= 2 && vessel_shown {
            return Ok((f, cam));
        }
    }
    Err("no sample scene among the first 1000 of the sample seed".into())
}

/// Writes the README sample frame into `dir`, and its panels into `preview` if given.
pub fn write_sample(dir: &Path, preview: Option<&Path>) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    let (f, cam) = sample_frame()?;
    if let Some(p) = preview {
        write_rgb_png(p, &panels(&f)?, &[]).map_err(err)?;
    }
    let names = ["rgb.png", "depth.png", "depth-gt.png", "depth-gt-mask.png"];
    write_maps(dir, names, &f)?;
    let (fx, fy, cx, cy) = scene::pinhole(cam.width, cam.height);
    write_text(
        &dir.join("intrinsics.json"),
        &format!(
            "{{\"fx\": {fx}, \"fy\": {fy}, \"cx\": {cx}, \"cy\": {cy}, \"width\": {}, \"height\": {}}}\n",
            cam.width, cam.height
        ),
    )?;
    println!("{}", Stats::of(&f).summary());
    Ok(())
}

/// Panels of frame `f` side by side: RGB, raw depth, GT depth (Turbo over a shared range,
/// holes black) and the materials (gray levels).
fn panels(f: &Frame) -> Result<RgbImage, String> {
    use dcirnet::io::preview::{colorize, is_valid_depth, side_by_side, PREVIEW_T_MIN};
    let (w, h) = (f.width, f.height);
    let rgb = RgbImage::new(w, h, f.rgb.clone()).map_err(err)?;
    let depth = |d: &[f32]| colorize(d, w, h, 0.3, 1.5, PREVIEW_T_MIN, is_valid_depth, [0; 3]);
    let raw: Vec<f32> = millimetres(&f.raw)
        .iter()
        .map(|&u| u as f32 / 1000.0)
        .collect();
    let gt: Vec<f32> = gt_millimetres(f)
        .iter()
        .map(|&u| u as f32 / 1000.0)
        .collect();
    let m: Vec<u8> = f.material.iter().flat_map(|&c| [c * 80; 3]).collect();
    let material = RgbImage::new(w, h, m).map_err(err)?;
    side_by_side(&[&rgb, &depth(&raw), &depth(&gt), &material]).map_err(err)
}

/// `--preview PNG`: the panels of one test frame of each of the first `frames` scenes of
/// `seed`, one row each.
fn write_preview(path: &Path, seed: u64, frames: usize) -> Result<(), String> {
    let mut rows: Vec<RgbImage> = Vec::new();
    for i in 0..frames {
        let key = scene_key(seed, Split::Test, i as u64);
        let (_, f) = render_view(key, i % PERSPECTIVES, 320, 240);
        println!("frame {i}: {}", Stats::of(&f).summary());
        rows.push(panels(&f)?);
    }
    let width = rows.first().map_or(1, |r| r.width);
    let data: Vec<u8> = rows.iter().flat_map(|r| r.data.iter().copied()).collect();
    let img = RgbImage::new(width, data.len() as u32 / (3 * width), data).map_err(err)?;
    write_rgb_png(path, &img, &[]).map_err(err)
}

fn number<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> Result<T, String> {
    match crate::flag(args, name) {
        None => Ok(default),
        Some(v) => v
            .parse()
            .map_err(|_| format!("{name} {v}: not a non-negative integer")),
    }
}

/// `synth --out DIR [--train N] [--test M] [--seed S] [--size WxH] [--overwrite]
/// [--threads T]`, `synth --sample DIR [--preview PNG]` or `synth --preview PNG [--seed S] [--frames N]`.
pub fn run(args: &[String]) -> Result<(), String> {
    let preview = crate::flag(args, "--preview").map(Path::new);
    if let Some(dir) = crate::flag(args, "--sample") {
        return write_sample(Path::new(dir), preview);
    }
    if let Some(png) = preview {
        let frames = number(args, "--frames", 4)?;
        return write_preview(png, number(args, "--seed", 1)?, frames);
    }
    let out = crate::flag(args, "--out").ok_or(
        "usage: cargo xtask synth --out DIR [--train N] [--test M] [--seed S] [--size WxH] \
         [--overwrite] [--threads T] | cargo xtask synth --sample DIR \
         | cargo xtask synth --preview PNG [--seed S] [--frames N]",
    )?;
    let (width, height) = match crate::flag(args, "--size") {
        None => (320, 240),
        Some(s) => crate::parse_pair(s, "WxH", "width", "height")?,
    };
    let o = Options {
        out: PathBuf::from(out),
        train: number(args, "--train", 1600)?,
        test: number(args, "--test", 200)?,
        seed: number(args, "--seed", 1)?,
        width: u32::try_from(width).map_err(|_| format!("width {width} is too large"))?,
        height: u32::try_from(height).map_err(|_| format!("height {height} is too large"))?,
        overwrite: args.iter().any(|a| a == "--overwrite"),
        threads: number(args, "--threads", 0)?,
    };
    let start = std::time::Instant::now();
    let stats = generate(&o)?;
    println!(
        "wrote {} train + {} test frames at {}x{} to {} in {:.1} s",
        o.train,
        o.test,
        o.width,
        o.height,
        o.out.display(),
        start.elapsed().as_secs_f64()
    );
    println!("{}", stats.summary());
    Ok(())
}

#[cfg(test)]
mod tests;
