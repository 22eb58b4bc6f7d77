//! Batch inputs of `complete`: listing a directory or a glob pattern, and pairing RGB images
//! with depth maps.
//!
//! **Listing.** A directory gives the files directly inside it (not its subdirectories) whose
//! extension fits the role: `.png`, `.jpg`, `.jpeg` for RGB; `.png`, `.exr`, `.npy` for depth
//! (any case). A glob pattern (quote it so the shell leaves it alone) gives every file it
//! matches, whatever the extension. A file's *relative name* is its path below the directory,
//! or below the pattern's leading components that hold no `*`, `?` or `[`, without the
//! extension.
//!
//! **Pairing rule.** In every component of the relative name the first occurrence of the role
//! word is removed, ignoring case: `rgb`, `color` or `colour` (tried in that order) for RGB
//! images, `depth` for depth maps. Files pair when what is left is equal. So `rgb/0001.png`
//! pairs with `depth/0001.png`, `left_rgb_7.jpg` with `left_depth_7.npy`, and TransCG's
//! `'scene1/*/rgb1.png'` with `'scene1/*/depth1.png'` (both give `0/1`, `1/1`, ...). Every file
//! on each side must find exactly one partner: an unpaired file or two files with the same
//! name left are an error naming them, before any frame is run.

use dcirnet::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

/// The two roles a batch input plays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// RGB images.
    Rgb,
    /// Raw depth maps.
    Depth,
}

impl Role {
    fn words(self) -> &'static [&'static str] {
        match self {
            Role::Rgb => &["rgb", "color", "colour"],
            Role::Depth => &["depth"],
        }
    }

    fn extensions(self) -> &'static [&'static str] {
        match self {
            Role::Rgb => &["png", "jpg", "jpeg"],
            Role::Depth => &["png", "exr", "npy"],
        }
    }

    fn name(self) -> &'static str {
        match self {
            Role::Rgb => "RGB images",
            Role::Depth => "depth maps",
        }
    }
}

/// One RGB-D pair of a batch.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pair {
    /// The name both files share after the role words are removed.
    pub key: String,
    /// The RGB image.
    pub rgb: PathBuf,
    /// The depth map.
    pub depth: PathBuf,
    /// The depth map's relative name (no extension): the outputs' names below their
    /// directories.
    pub name: PathBuf,
}

fn has_glob_chars(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// Whether `path` is a batch input: an existing directory, or a glob pattern (with `*`, `?` or
/// `[`) that is not itself an existing file.
pub fn is_batch_input(path: &Path) -> bool {
    path.is_dir() || (!path.exists() && has_glob_chars(&path.to_string_lossy()))
}

/// A listed file: its path and its relative name (no extension).
struct Listed {
    path: PathBuf,
    name: PathBuf,
}

fn without_extension(rel: &Path) -> PathBuf {
    rel.with_extension("")
}

/// The files of a directory or glob for `role` (see the module docs), sorted.
fn list(spec: &Path, role: Role) -> Result<Vec<Listed>> {
    let mut out = Vec::new();
    if spec.is_dir() {
        let entries = std::fs::read_dir(spec)
            .map_err(|e| Error::file(spec, format!("cannot list the directory: {e}")))?;
        for entry in entries {
            let entry =
                entry.map_err(|e| Error::file(spec, format!("cannot list the directory: {e}")))?;
            let path = entry.path();
            let ext_ok = path
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| role.extensions().iter().any(|x| e.eq_ignore_ascii_case(x)));
            if ext_ok && path.is_file() {
                let rel = path.strip_prefix(spec).unwrap_or(&path);
                out.push(Listed {
                    name: without_extension(rel),
                    path,
                });
            }
        }
    } else {
        let pattern = spec.to_string_lossy();
        let base: PathBuf = spec
            .components()
            .take_while(|c| !has_glob_chars(&c.as_os_str().to_string_lossy()))
            .collect();
        let paths = glob::glob(&pattern)
            .map_err(|e| Error::file(spec, format!("not a valid glob pattern: {e}")))?;
        for p in paths {
            let path =
                p.map_err(|e| Error::file(e.path(), format!("cannot read: {}", e.error())))?;
            if path.is_file() {
                let rel = path.strip_prefix(&base).unwrap_or(&path).to_path_buf();
                out.push(Listed {
                    name: without_extension(&rel),
                    path,
                });
            }
        }
    }
    if out.is_empty() {
        let what = if spec.is_dir() {
            format!(
                "holds no {} (files ending in .{})",
                role.name(),
                role.extensions().join(", .")
            )
        } else {
            format!("matches no {}", role.name())
        };
        return Err(Error::file(spec, what));
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(out)
}

/// `name` with the role word removed from each component (see the module docs), as a string
/// with `/` between components.
pub fn pairing_key(name: &Path, role: Role) -> String {
    let parts: Vec<String> = name
        .components()
        .filter_map(|c| match c {
            Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .map(|part| {
            let lower = part.to_ascii_lowercase();
            for w in role.words() {
                if let Some(i) = lower.find(w) {
                    return format!("{}{}", &part[..i], &part[i + w.len()..]);
                }
            }
            part
        })
        .collect();
    parts.join("/")
}

fn keyed(files: Vec<Listed>, role: Role) -> Result<BTreeMap<String, Listed>> {
    let mut map: BTreeMap<String, Listed> = BTreeMap::new();
    for f in files {
        let key = pairing_key(&f.name, role);
        if let Some(other) = map.get(&key) {
            return Err(Error::file(
                &f.path,
                format!(
                    "has the same name as {} once the {} word is removed (\"{key}\"); pairing needs one file per name",
                    other.path.display(),
                    match role {
                        Role::Rgb => "rgb/color",
                        Role::Depth => "depth",
                    }
                ),
            ));
        }
        map.insert(key, f);
    }
    Ok(map)
}

/// Lists both inputs and pairs them by the rule of the module docs, in the RGB images' order.
pub fn pair_inputs(rgb: &Path, depth: &Path) -> Result<Vec<Pair>> {
    let rgb_files = keyed(list(rgb, Role::Rgb)?, Role::Rgb)?;
    let mut depth_files = keyed(list(depth, Role::Depth)?, Role::Depth)?;
    let (n_rgb, n_depth) = (rgb_files.len(), depth_files.len());
    let mut pairs = Vec::with_capacity(n_rgb);
    let mut lonely_rgb = Vec::new();
    for (key, r) in rgb_files {
        match depth_files.remove(&key) {
            Some(d) => pairs.push(Pair {
                key,
                rgb: r.path,
                depth: d.path,
                name: d.name,
            }),
            None => lonely_rgb.push((key, r.path)),
        }
    }
    let counts = format!("{n_rgb} RGB images, {n_depth} depth maps");
    if let Some((key, path)) = lonely_rgb.first() {
        return Err(Error::file(
            path,
            format!(
                "no depth map in {} pairs with it (looked for the name \"{key}\" once \"depth\" is removed); {counts}, {} unpaired",
                depth.display(),
                lonely_rgb.len() + depth_files.len()
            ),
        ));
    }
    if let Some((key, d)) = depth_files.iter().next() {
        return Err(Error::file(
            &d.path,
            format!(
                "no RGB image in {} pairs with it (looked for the name \"{key}\" once \"rgb\"/\"color\" is removed); {counts}, {} unpaired",
                rgb.display(),
                depth_files.len()
            ),
        ));
    }
    Ok(pairs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(p: &Path) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, b"x").unwrap();
    }

    #[test]
    fn keys_drop_the_role_word_once_per_component() {
        assert_eq!(pairing_key(Path::new("0/rgb1"), Role::Rgb), "0/1");
        assert_eq!(pairing_key(Path::new("0/depth1"), Role::Depth), "0/1");
        assert_eq!(pairing_key(Path::new("Left_RGB_7"), Role::Rgb), "Left__7");
        assert_eq!(
            pairing_key(Path::new("left_Depth_7"), Role::Depth),
            "left__7"
        );
        assert_eq!(pairing_key(Path::new("0001_color"), Role::Rgb), "0001_");
        // Only the first occurrence: "rgbrgb" keeps one.
        assert_eq!(pairing_key(Path::new("rgbrgb"), Role::Rgb), "rgb");
        assert_eq!(pairing_key(Path::new("frame"), Role::Depth), "frame");
    }

    #[test]
    fn directories_pair_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let (r, d) = (dir.path().join("rgb"), dir.path().join("depth"));
        for n in ["b.png", "a.jpg", "notes.txt"] {
            touch(&r.join(n));
        }
        for n in ["a.npy", "b.exr", "readme.md"] {
            touch(&d.join(n));
        }
        touch(&r.join("sub/c.png")); // subdirectories are not listed
        let pairs = pair_inputs(&r, &d).unwrap();
        let got: Vec<(String, PathBuf, PathBuf, PathBuf)> = pairs
            .into_iter()
            .map(|p| (p.key, p.rgb, p.depth, p.name))
            .collect();
        assert_eq!(
            got,
            [
                ("a".into(), r.join("a.jpg"), d.join("a.npy"), "a".into()),
                ("b".into(), r.join("b.png"), d.join("b.exr"), "b".into()),
            ]
        );
    }

    #[test]
    fn globs_pair_across_subdirectories() {
        let dir = tempfile::tempdir().unwrap();
        let s = dir.path().join("scene1");
        for p in ["0", "1"] {
            touch(&s.join(p).join("rgb1.png"));
            touch(&s.join(p).join("depth1.png"));
            touch(&s.join(p).join("depth1-gt.png"));
        }
        let rgb = s.join("*").join("rgb1.png");
        let depth = s.join("*").join("depth1.png");
        assert!(
            is_batch_input(&rgb) && is_batch_input(&s) && !is_batch_input(&s.join("0/rgb1.png"))
        );
        let pairs = pair_inputs(&rgb, &depth).unwrap();
        assert_eq!(pairs.len(), 2);
        assert_eq!(pairs[1].key, "1/1");
        assert_eq!(pairs[1].depth, s.join("1/depth1.png"));
        assert_eq!(pairs[1].name, Path::new("1/depth1"));
    }

    #[test]
    fn mismatches_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let (r, d) = (dir.path().join("rgb"), dir.path().join("depth"));
        for n in ["a.png", "b.png"] {
            touch(&r.join(n));
        }
        touch(&d.join("a.png"));
        let e = pair_inputs(&r, &d).unwrap_err().to_string();
        assert!(e.contains("b.png: no depth map in"), "{e}");
        assert!(e.contains("2 RGB images, 1 depth maps, 1 unpaired"), "{e}");
        touch(&d.join("b.png"));
        touch(&d.join("c.exr"));
        let e = pair_inputs(&r, &d).unwrap_err().to_string();
        assert!(e.contains("c.exr: no RGB image in"), "{e}");
        // Two files with the same name left.
        touch(&r.join("c.jpg"));
        touch(&r.join("c.png"));
        let e = pair_inputs(&r, &d).unwrap_err().to_string();
        assert!(e.contains("c.png: has the same name as"), "{e}");
        let e = pair_inputs(&dir.path().join("none-*.png"), &d)
            .unwrap_err()
            .to_string();
        assert!(e.contains("matches no RGB images"), "{e}");
        std::fs::create_dir(dir.path().join("empty")).unwrap();
        let e = pair_inputs(&dir.path().join("empty"), &d)
            .unwrap_err()
            .to_string();
        assert!(e.contains("holds no RGB images"), "{e}");
    }
}
