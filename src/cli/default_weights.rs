//! The default weights rule of the commands (`complete`, `eval`, `bench`, `serve`):
//! `--weights FILE`, else
//! `$DCIRNET_WEIGHTS`, else the bundled `assets/dcirnet-tiny.safetensors` looked up in the
//! current directory, next to the crate's sources, then next to the executable.

use dcirnet::{Error, Result};
use std::path::{Path, PathBuf};

/// The bundled default model, relative to each place [`default_weight_dirs`] lists.
pub const DEFAULT_WEIGHTS: &str = "assets/dcirnet-tiny.safetensors";

/// Where the bundled model is looked for, in order: the current directory, the crate's
/// directory (`CARGO_MANIFEST_DIR` at build time) and the executable's directory.
pub fn default_weight_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![
        PathBuf::from("."),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")),
    ];
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(Path::to_path_buf))
    {
        dirs.push(dir);
    }
    dirs
}

/// The weights to use: `given`, `$DCIRNET_WEIGHTS`, or the first [`DEFAULT_WEIGHTS`] found in
/// [`default_weight_dirs`]. The error, when there is none, says where it looked and how to pass
/// `--weights`.
pub fn weights_path(given: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("DCIRNET_WEIGHTS") {
        return Ok(PathBuf::from(p));
    }
    let dirs = default_weight_dirs();
    if let Some(p) = dirs
        .iter()
        .map(|d| d.join(DEFAULT_WEIGHTS))
        .find(|p| p.is_file())
    {
        return Ok(p);
    }
    let looked: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    Err(Error::file(
        DEFAULT_WEIGHTS,
        format!(
            "no default model found (looked in {}); pass --weights FILE (a dcirnet safetensors file) or set DCIRNET_WEIGHTS",
            looked.join(", ")
        ),
    ))
}
