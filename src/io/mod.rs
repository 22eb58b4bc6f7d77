//! Input and output: depth maps, RGB images, RGB-D frames, resizes, previews, point clouds, intrinsics,
//! atomic file writing, and tensor layouts.
//!
//! Every reader returns a one-line [`crate::Error::File`] naming the file and the problem, and
//! checks every size a file claims against [`limits`] before allocating it; each has a
//! `*_bytes` form reading from memory (`origin` names the bytes in errors);
//! every writer goes through [`atomic::write_atomic`] (no partial files, never an input
//! overwritten).

pub mod atomic;
pub mod bytes;
pub mod compare;
pub mod depth;
pub mod depth_out;
pub mod exr;
pub mod frame;
pub mod image;
pub mod input;
pub mod intrinsics;
pub mod layout;
pub mod limits;
pub mod npy;
pub mod pointcloud;
pub mod preview;
pub mod resize;

pub use depth::{
    read_depth, read_depth_bytes, read_depth_with, write_depth_exr, DepthMap, DepthReadOptions,
};
pub use image::{read_rgb, read_rgb_bytes, RgbImage};
pub use intrinsics::Intrinsics;
