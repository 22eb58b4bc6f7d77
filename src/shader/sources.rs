//! The WGSL sources, compiled into the library so that nothing is read from disk at run time.
//! The table is the `shaders/` folder itself (listed by `build.rs`): a file cannot be left out.

// `SHADERS` and `SNIPPETS`: every `shaders/*.wgsl` and `shaders/shared/*.wgsl`, by name, as
// `build.rs` lists them.
include!(concat!(env!("OUT_DIR"), "/shaders.rs"));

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
