//! dcirnet in the browser: the WebAssembly side of the page in `web/www/` (see README
//! "In the browser"). Built for `wasm32-unknown-unknown` only; natively this crate is empty.
#![cfg(target_arch = "wasm32")]
