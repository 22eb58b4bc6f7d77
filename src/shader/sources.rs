//! The WGSL sources, compiled into the library so that nothing is read from disk at run time.

macro_rules! table {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../../shaders/", $name, ".wgsl")))),*]
    };
}

/// Kernels: one file per kernel family and profile.
#[rustfmt::skip]
const SHADERS: &[(&str, &str)] = table![
    "affinity",
    "depthwise",
    "elementwise",
    "fusion_gate",
    "gemm_cpu",
    "gemm_gpu",
    "layernorm",
    "pixel",
    "prepare_input",
    "propagate",
    "resize",
    "space_to_depth",
    "texture_io",
    "window_attention",
];

/// Snippets shared between kernels (`#import name`).
#[rustfmt::skip]
const SNIPPETS: &[(&str, &str)] = table![
    "shared/epilogue",
    "shared/gelu",
    "shared/grid",
    "shared/im2col",
    "shared/lanes",
];

/// Names of every kernel source.
pub fn shader_names() -> impl Iterator<Item = &'static str> {
    SHADERS.iter().map(|(n, _)| *n)
}

/// The source of kernel `name`.
pub fn shader_source(name: &str) -> Option<&'static str> {
    SHADERS.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}

/// The source of snippet `name` (without the `shared/` prefix).
pub fn snippet_source(name: &str) -> Option<&'static str> {
    SNIPPETS
        .iter()
        .find(|(n, _)| n.strip_prefix("shared/") == Some(name))
        .map(|(_, s)| *s)
}
