//! The headless renderer of the `headless_render` example, everything but argument parsing: a
//! host that owns its wgpu device, uploads an RGB-D frame as textures, records dcirnet and then
//! its own render pass into one command encoder, submits once and writes the frame to PNG.
//!
//! The image has two halves: on the left the completed depth through Turbo (the colours of
//! `dcirnet::io::preview`, over the raw depth's range, holes black); on the right the completed
//! depth as a point cloud coloured by the RGB frame, seen from the camera swung
//! [`RenderOptions::orbit_degrees`] around the cloud's centre.
//!
//! `tests/example_render.rs` includes this file, so the test runs the example's own path.

use dcirnet::io::depth::{DepthMap, DepthReadOptions};
use dcirnet::io::frame::read_rgbd;
use dcirnet::io::image::{write_rgb_png, RgbImage};
use dcirnet::io::intrinsics::{Intrinsics, TRANSCG_RESOLUTION};
use dcirnet::io::pointcloud::back_project;
use dcirnet::io::preview::{shared_range, turbo, PREVIEW_T_MIN};
use dcirnet::wgpu::{self, util::DeviceExt};
use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, Error, FrameInput, Result};
use glam::camera::rh::{proj::directx::perspective, view::look_at_mat4};
use glam::{Mat4, Quat, Vec3};
use std::path::{Path, PathBuf};

/// The colour target's format (its bytes are the PNG's, alpha dropped).
const TARGET_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Behind the point cloud (RGB bytes).
pub const BACKGROUND: [u8; 3] = [15, 15, 20];
/// Entries of the colour-map look-up table.
const LUT_ENTRIES: u32 = 256;

/// A device and queue the host created, with the adapter's description.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: wgpu::AdapterInfo,
}

/// The adapter a headless renderer picks: high performance, no surface; `WGPU_BACKEND` narrows
/// the backends searched.
pub fn adapter() -> Result<wgpu::Adapter> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        ..Default::default()
    }))
    .map_err(|e| Error::NoAdapter(format!("no GPU adapter for the headless renderer: {e}")))
}

/// A device on `adapter` with `features` and `limits`.
pub fn request_device(
    adapter: &wgpu::Adapter,
    features: wgpu::Features,
    limits: wgpu::Limits,
) -> Result<Gpu> {
    let info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("headless-renderer"),
        required_features: features,
        required_limits: limits,
        ..Default::default()
    }))
    .map_err(|e| Error::DeviceRequest {
        adapter: info.name.clone(),
        reason: e.to_string(),
    })?;
    Ok(Gpu {
        device,
        queue,
        adapter: info,
    })
}

/// The renderer's device, created as a host does: it asks dcirnet what it needs before
/// `request_device` and adds that to its own needs (none beyond WebGPU's here).
pub fn headless() -> Result<Gpu> {
    let adapter = adapter()?;
    let features = DepthCompleter::required_features();
    let limits = DepthCompleter::required_limits();
    request_device(&adapter, features, limits)
}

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

/// The camera of the point-cloud half. The frame's own camera sits at the origin looking down
/// −z (the y-up world of `render.wgsl`); this one looks at the centre of the raw depth's points
/// from that camera's direction swung `degrees` about the vertical, with the frame camera's
/// vertical field of view, just far enough back for 98 % of the points to be in view (a few
/// stray readings do not shrink the picture).
pub fn orbit_camera(scene: &Scene, degrees: f32, aspect: f32) -> Result<Mat4> {
    let points: Vec<Vec3> = back_project(&scene.raw, &scene.intrinsics, None)?
        .iter()
        .map(|p| Vec3::new(p.xyz[0], -p.xyz[1], -p.xyz[2]))
        .collect();
    if points.is_empty() {
        return Err(Error::Shape(
            "the raw depth has no valid pixel to centre the point-cloud view on".into(),
        ));
    }
    let centre = points.iter().sum::<Vec3>() / points.len() as f32;
    let back = Quat::from_rotation_y(degrees.to_radians()) * (-centre).normalize_or(Vec3::Z);
    let right = (-back).cross(Vec3::Y).normalize_or(Vec3::X);
    let up = right.cross(-back);
    let k = &scene.intrinsics;
    let tan_y = k.height as f32 / (2.0 * k.fy as f32);
    let tan_x = aspect * tan_y;
    // The eye distance at which each point is just inside the view.
    let mut needed: Vec<f32> = points
        .iter()
        .map(|&p| {
            let q = p - centre;
            q.dot(back) + (q.dot(right).abs() / tan_x).max(q.dot(up).abs() / tan_y)
        })
        .collect();
    needed.sort_by(f32::total_cmp);
    let distance = (1.05 * needed[(needed.len() - 1) * 98 / 100]).max(1e-3);
    let eye = centre + back * distance;
    // wgpu's clip space is DirectX's: y up, depth 0..1 (what `Mat4::perspective_rh` gave before
    // glam 0.34 moved the camera constructors into `glam::camera`).
    let proj = perspective(
        2.0 * tan_y.atan(),
        aspect,
        0.01 * distance,
        100.0 * distance,
    );
    Ok(proj * look_at_mat4(eye, centre, Vec3::Y))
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

/// A texture copied into a mappable buffer, rows padded to wgpu's 256-byte alignment.
struct Readback {
    buffer: wgpu::Buffer,
    row: usize,
    padded_row: usize,
    rows: usize,
}

impl Readback {
    /// Records the copy of `texture` (`texel_bytes` per texel) into a new buffer.
    fn record(
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        texel_bytes: u32,
    ) -> Self {
        let size = texture.size();
        let row = size.width * texel_bytes;
        let padded_row =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("headless-renderer/readback"),
            size: padded_row as u64 * size.height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_row),
                    rows_per_image: None,
                },
            },
            size,
        );
        Readback {
            buffer,
            row: row as usize,
            padded_row: padded_row as usize,
            rows: size.height as usize,
        }
    }

    /// Waits for the copy (already submitted) and returns the rows without their padding.
    fn bytes(&self, gpu: &Gpu) -> Result<Vec<u8>> {
        let slice = self.buffer.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu {
                action: "waiting for the frame".into(),
                reason: e.to_string(),
            })?;
        let mapped = slice.get_mapped_range().map_err(|e| Error::Gpu {
            action: "mapping the read-back buffer".into(),
            reason: e.to_string(),
        })?;
        let mut out = Vec::with_capacity(self.row * self.rows);
        for r in mapped.chunks(self.padded_row).take(self.rows) {
            out.extend_from_slice(&r[..self.row]);
        }
        Ok(out)
    }
}

/// What the example was asked to do.
pub struct Args {
    pub rgb: PathBuf,
    pub depth: PathBuf,
    pub weights: PathBuf,
    /// Where the intrinsics come from.
    pub camera: Camera,
    pub output: PathBuf,
    /// The image size (width, height); `None`: two frame-sized halves.
    pub size: Option<(u32, u32)>,
}

/// The intrinsics of the frame.
pub enum Camera {
    /// `fx fy cx cy` in pixels of the input frame.
    Pixels([f64; 4]),
    /// A TransCG `camIntrinsics` `.npy` (at 1280x720) or a JSON file (see `dcirnet::io::intrinsics`).
    File(PathBuf),
    /// DREDS' simulated camera at the frame's size.
    DredsSim,
}

impl Camera {
    fn at(&self, width: u32, height: u32) -> Result<Intrinsics> {
        let k = match self {
            Camera::Pixels([fx, fy, cx, cy]) => Intrinsics {
                fx: *fx,
                fy: *fy,
                cx: *cx,
                cy: *cy,
                width,
                height,
            },
            Camera::File(p) => Intrinsics::read(p, TRANSCG_RESOLUTION)?.scaled_to(width, height),
            Camera::DredsSim => Intrinsics::dreds_sim(width, height),
        };
        k.validate()
            .map_err(|e| Error::Shape(format!("intrinsics: {e}")))?;
        Ok(k)
    }
}

/// A finished run: the device, the completer and the frame it rendered, and the result.
pub struct Run {
    pub gpu: Gpu,
    pub completer: DepthCompleter,
    pub scene: Scene,
    pub rendered: Rendered,
}

/// Reads the frame, creates the headless device and the completer on it, renders and writes
/// the PNG atomically (never over an input).
pub fn run(args: &Args) -> Result<Run> {
    let (rgb, raw) = read_rgbd(&args.rgb, &args.depth, &DepthReadOptions::default())?;
    let intrinsics = args.camera.at(raw.width, raw.height)?;
    let net = DcirNet::open(&args.weights)?;
    let gpu = headless()?;
    let options = CompleterOptions::new(raw.height as usize, raw.width as usize);
    let completer = DepthCompleter::from_device(
        &gpu.device,
        &gpu.queue,
        Some(gpu.adapter.clone()),
        &net,
        &options,
    )?;
    let renderer = Renderer::new(&gpu)?;
    let scene = Scene {
        rgb,
        raw,
        intrinsics,
    };
    let mut render_options = RenderOptions::for_frame(scene.raw.width, scene.raw.height);
    if let Some(size) = args.size {
        render_options.size = size;
    }
    let rendered = renderer.render(&gpu, &completer, &scene, &render_options)?;
    let inputs: [&Path; 3] = [&args.rgb, &args.depth, &args.weights];
    write_rgb_png(&args.output, &rendered.image, &inputs)?;
    Ok(Run {
        gpu,
        completer,
        scene,
        rendered,
    })
}
