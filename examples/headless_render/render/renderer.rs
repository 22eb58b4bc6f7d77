//! The render pass: pipelines, the frame's textures, dcirnet and the two draws recorded into one
//! encoder, one submit, the image and the completed depth read back.

use super::camera::orbit_camera;
use super::device::{Gpu, Readback};
use dcirnet::io::depth::DepthMap;
use dcirnet::io::image::RgbImage;
use dcirnet::io::intrinsics::Intrinsics;
use dcirnet::io::preview::{shared_range, turbo, PREVIEW_T_MIN};
use dcirnet::wgpu::{self, util::DeviceExt};
use dcirnet::{DepthCompleter, Error, FrameInput, Result};

/// The colour target's format (its bytes are the PNG's, alpha dropped).
const TARGET_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Behind the point cloud (RGB bytes).
pub const BACKGROUND: [u8; 3] = [15, 15, 20];
/// Entries of the colour-map look-up table.
const LUT_ENTRIES: u32 = 256;

/// One RGB-D frame and its camera.
pub struct Scene {
    pub rgb: RgbImage,
    /// Raw depth, metres (0 = missing).
    pub raw: DepthMap,
    /// Intrinsics at the frame's size.
    pub intrinsics: Intrinsics,
}

/// How to draw.
#[derive(Clone, Copy, Debug)]
pub struct RenderOptions {
    /// The whole image (width, height): the colour map on the left half, the cloud on the right.
    pub size: (u32, u32),
    /// How far the point-cloud camera swings around the cloud's centre (about the vertical).
    pub orbit_degrees: f32,
}

impl RenderOptions {
    /// Two frame-sized halves side by side, the cloud seen from 30° to the side.
    pub fn for_frame(width: u32, height: u32) -> Self {
        RenderOptions {
            size: (2 * width, height),
            orbit_degrees: 30.0,
        }
    }
}

/// What one frame gives: the image and the depth that dcirnet wrote into the output texture
/// (read back from the texture itself).
pub struct Rendered {
    pub image: RgbImage,
    pub depth: DepthMap,
}

/// The uniform block of `render.wgsl` (`View`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ViewUniform {
    view_proj: [f32; 16],
    intrinsics: [f32; 4],
    range: [f32; 4],
    viewport: [f32; 4],
    frame: [u32; 4],
}

/// Pipelines and resources that do not change from frame to frame.
pub struct Renderer {
    layout: wgpu::BindGroupLayout,
    colormap: wgpu::RenderPipeline,
    points: wgpu::RenderPipeline,
    lut: wgpu::TextureView,
}

fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Texture {
            // R32Float is not filterable without a feature; every read is a textureLoad.
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn gpu_error(action: &str) -> impl FnOnce(wgpu::Error) -> Error + '_ {
    move |e| Error::Gpu {
        action: action.into(),
        reason: e.to_string(),
    }
}

impl Renderer {
    /// Builds the two pipelines (WGSL errors come back as [`Error::Gpu`]).
    pub fn new(gpu: &Gpu) -> Result<Self> {
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("headless-renderer/render.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("render.wgsl").into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("headless-renderer/view"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                texture_entry(1),
                texture_entry(2),
                texture_entry(3),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("headless-renderer"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |label, vs, fs, topology, depth_test: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(depth_test),
                    depth_compare: Some(if depth_test {
                        wgpu::CompareFunction::Less
                    } else {
                        wgpu::CompareFunction::Always
                    }),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(TARGET_FORMAT.into())],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let colormap = pipeline(
            "headless-renderer/colormap",
            "vs_fullscreen",
            "fs_colormap",
            wgpu::PrimitiveTopology::TriangleList,
            false,
        );
        let points = pipeline(
            "headless-renderer/points",
            "vs_points",
            "fs_points",
            wgpu::PrimitiveTopology::PointList,
            true,
        );
        let lut_bytes: Vec<u8> = (0..LUT_ENTRIES)
            .flat_map(|k| {
                let [r, g, b] = turbo(k as f32 / (LUT_ENTRIES - 1) as f32);
                [r, g, b, 255]
            })
            .collect();
        let lut = upload(
            gpu,
            "headless-renderer/turbo-lut",
            TARGET_FORMAT,
            (LUT_ENTRIES, 1),
            &lut_bytes,
        )
        .create_view(&Default::default());
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu_error("building the render pipelines")(e));
        }
        Ok(Renderer {
            layout,
            colormap,
            points,
            lut,
        })
    }

    /// Renders one frame: uploads it as textures, records `completer` and then the render pass
    /// into one encoder, submits once and reads the image and the completed depth back.
    pub fn render(
        &self,
        gpu: &Gpu,
        completer: &DepthCompleter,
        scene: &Scene,
        options: &RenderOptions,
    ) -> Result<Rendered> {
        let (w, h) = scene.raw.size();
        let (fh, fw) = completer.options().frame;
        if scene.rgb.size() != (w, h) || (fw, fh) != (w as usize, h as usize) {
            return Err(Error::Shape(format!(
                "the RGB image is {}x{}, the raw depth {w}x{h}, the completer's frame {fw}x{fh}; they must agree",
                scene.rgb.width, scene.rgb.height
            )));
        }
        let (out_w, out_h) = options.size;
        if out_w < 2 || out_h == 0 {
            return Err(Error::Shape(format!(
                "the rendered image must be at least 2x1 pixels, not {out_w}x{out_h}"
            )));
        }
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);

        // The frame as the host's textures: RGBA8 colour and R32Float raw depth in metres.
        let rgba: Vec<u8> = scene
            .rgb
            .data
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect();
        let rgb_tex = upload(
            gpu,
            "frame/rgb",
            wgpu::TextureFormat::Rgba8Unorm,
            (w, h),
            &rgba,
        );
        let raw_tex = upload(
            gpu,
            "frame/raw-depth",
            wgpu::TextureFormat::R32Float,
            (w, h),
            bytemuck::cast_slice(&scene.raw.metres),
        );
        let completed = completer.create_output_texture(device);
        let completed_view = completed.create_view(&Default::default());
        let rgb_view = rgb_tex.create_view(&Default::default());

        // The colour map on the left half, the cloud on the right.
        let left = [0.0, 0.0, (out_w / 2) as f32, out_h as f32];
        let right = [left[2], 0.0, (out_w - out_w / 2) as f32, out_h as f32];
        let (lo, hi) = shared_range(&[&scene.raw]).unwrap_or((0.0, 0.0));
        let k = &scene.intrinsics;
        let uniform = ViewUniform {
            view_proj: orbit_camera(scene, options.orbit_degrees, right[2] / right[3])?
                .to_cols_array(),
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            range: [lo, hi, PREVIEW_T_MIN, 0.0],
            viewport: left,
            frame: [w, h, 0, 0],
        };
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("headless-renderer/view"),
            contents: bytemuck::bytes_of(&uniform),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("headless-renderer/view"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&completed_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::TextureView(&rgb_view),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&self.lut),
                },
            ],
        });
        let target = render_target(
            device,
            "headless-renderer/colour",
            TARGET_FORMAT,
            (out_w, out_h),
        );
        let depth_buffer =
            render_target(device, "headless-renderer/z", DEPTH_FORMAT, (out_w, out_h));

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("headless-renderer/frame"),
        });
        // dcirnet's whole inference, recorded into the host's encoder (no submit inside).
        completer.encode(
            &mut encoder,
            FrameInput::Textures {
                rgb: &rgb_view,
                srgb: false,
                depth: &raw_tex.create_view(&Default::default()),
            },
            Some(&completed_view),
        )?;
        {
            let target_view = target.create_view(&Default::default());
            let depth_view = depth_buffer.create_view(&Default::default());
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("headless-renderer/pass"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: BACKGROUND[0] as f64 / 255.0,
                            g: BACKGROUND[1] as f64 / 255.0,
                            b: BACKGROUND[2] as f64 / 255.0,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &bind_group, &[]);
            pass.set_viewport(left[0], left[1], left[2], left[3], 0.0, 1.0);
            pass.set_pipeline(&self.colormap);
            pass.draw(0..3, 0..1);
            pass.set_viewport(right[0], right[1], right[2], right[3], 0.0, 1.0);
            pass.set_pipeline(&self.points);
            pass.draw(0..w * h, 0..1);
        }
        let image_copy = Readback::record(device, &mut encoder, &target, 4);
        let depth_copy = Readback::record(device, &mut encoder, &completed, 4);
        gpu.queue.submit([encoder.finish()]);
        let rgba = image_copy.bytes(gpu)?;
        let depth = depth_copy.bytes(gpu)?;
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu_error("rendering the frame")(e));
        }
        let image = RgbImage::new(
            out_w,
            out_h,
            rgba.chunks_exact(4)
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect(),
        )?;
        let depth = DepthMap::new(w, h, bytemuck::pod_collect_to_vec(&depth))?;
        Ok(Rendered { image, depth })
    }
}

/// A sampled texture holding `bytes` (rows of `size.0` texels, tightly packed).
fn upload(
    gpu: &Gpu,
    label: &str,
    format: wgpu::TextureFormat,
    size: (u32, u32),
    bytes: &[u8],
) -> wgpu::Texture {
    let usage = wgpu::TextureUsages::TEXTURE_BINDING;
    gpu.device.create_texture_with_data(
        &gpu.queue,
        &texture_desc(label, format, size, usage),
        wgpu::util::TextureDataOrder::LayerMajor,
        bytes,
    )
}

/// A texture to render into and copy out of.
fn render_target(
    device: &wgpu::Device,
    label: &str,
    format: wgpu::TextureFormat,
    size: (u32, u32),
) -> wgpu::Texture {
    let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
    device.create_texture(&texture_desc(label, format, size, usage))
}

/// A plain 2-D texture of `size` (width, height).
fn texture_desc<'a>(
    label: &'a str,
    format: wgpu::TextureFormat,
    (width, height): (u32, u32),
    usage: wgpu::TextureUsages,
) -> wgpu::TextureDescriptor<'a> {
    wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    }
}
