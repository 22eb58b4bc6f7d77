//! Input and output: tensor layouts (and, later, images, depth maps and point clouds).

pub mod layout;
