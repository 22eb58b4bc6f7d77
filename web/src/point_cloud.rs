//! The rotatable point cloud of the completed depth, drawn with wgpu on the page's canvas by
//! the device that ran the network ([`crate::device`]): a point list (`point_cloud.wgsl`) with
//! a depth buffer, orbited about the cloud's centre.

use bytemuck::{Pod, Zeroable};
use dcirnet::io::pointcloud::Point;
use dcirnet::{Error, Result};
use glam::camera::rh::proj::directx::perspective;
use glam::camera::rh::view::look_at_mat4;
use glam::{Mat4, Quat, Vec3};

/// One vertex: position in metres and RGBA8 colour.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    position: [f32; 3],
    colour: [u8; 4],
}

const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Vertical field of view of the view, radians.
const FOV_Y: f32 = 0.9;

/// The canvas, its pipeline and the cloud on the GPU.
pub struct PointCloudView {
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    pipeline: wgpu::RenderPipeline,
    uniform: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    depth: wgpu::TextureView,
    points: Option<(wgpu::Buffer, u32)>,
    /// The cloud's centre and the camera's distance from it (metres).
    centre: Vec3,
    distance: f32,
    /// The orbit: yaw, pitch (radians) and the distance's factor.
    orbit: (f32, f32, f32),
}

impl PointCloudView {
    /// The view on `surface`, `(width, height)` pixels, configured for `adapter`.
    pub fn new(
        device: &wgpu::Device,
        surface: wgpu::Surface<'static>,
        adapter: &wgpu::Adapter,
        (width, height): (u32, u32),
    ) -> Result<Self> {
        let config = surface
            .get_default_config(adapter, width, height)
            .ok_or_else(|| {
                Error::MissingCapability("the canvas cannot be drawn on by this adapter".into())
            })?;
        surface.configure(device, &config);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("dcirnet-web/point-cloud"),
            source: wgpu::ShaderSource::Wgsl(include_str!("point_cloud.wgsl").into()),
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dcirnet-web/view"),
            size: std::mem::size_of::<[[f32; 4]; 4]>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dcirnet-web/view"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dcirnet-web/view"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("dcirnet-web/point-cloud"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("dcirnet-web/point-cloud"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4],
                })],
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(config.format.into())],
            }),
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::PointList,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        let depth = depth_view(device, &config);
        Ok(PointCloudView {
            surface,
            config,
            pipeline,
            uniform,
            bind_group,
            depth,
            points: None,
            centre: Vec3::Z,
            distance: 1.0,
            orbit: (0.0, 0.0, 1.0),
        })
    }

    /// Replaces the cloud; the view starts where the camera stood, looking at its centre.
    pub fn set_points(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, points: &[Point]) {
        let vertices: Vec<Vertex> = points
            .iter()
            .map(|p| {
                let [r, g, b] = p.rgb.unwrap_or([200, 200, 200]);
                Vertex {
                    position: p.xyz,
                    colour: [r, g, b, 255],
                }
            })
            .collect();
        if vertices.is_empty() {
            self.points = None;
            return;
        }
        let sum: Vec3 = points.iter().map(|p| Vec3::from(p.xyz)).sum();
        self.centre = sum / points.len() as f32;
        self.distance = self.centre.length().max(0.1);
        self.orbit = (0.0, 0.0, 1.0);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dcirnet-web/points"),
            size: std::mem::size_of_val(vertices.as_slice()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        queue.write_buffer(&buffer, 0, bytemuck::cast_slice(&vertices));
        self.points = Some((buffer, vertices.len() as u32));
    }

    /// Sets the orbit: `yaw` and `pitch` in radians, `zoom` the distance's factor.
    pub fn orbit(&mut self, yaw: f32, pitch: f32, zoom: f32) {
        let pitch = pitch.clamp(-1.5, 1.5);
        self.orbit = (yaw, pitch, zoom.clamp(0.05, 20.0));
    }

    /// Matches the canvas's new size.
    pub fn resize(&mut self, device: &wgpu::Device, width: u32, height: u32) {
        if width == 0 || height == 0 {
            return;
        }
        self.config.width = width;
        self.config.height = height;
        self.surface.configure(device, &self.config);
        self.depth = depth_view(device, &self.config);
    }

    /// Draws the cloud (or an empty view) on the canvas.
    pub fn draw(&self, device: &wgpu::Device, queue: &wgpu::Queue) {
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            // Lost, outdated or occluded: the next draw (a resize, a turn) tries again.
            _ => return,
        };
        queue.write_buffer(
            &self.uniform,
            0,
            bytemuck::cast_slice(&self.view_proj().to_cols_array()),
        );
        let target = frame.texture.create_view(&Default::default());
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("dcirnet-web/point-cloud"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: 0.08,
                            g: 0.09,
                            b: 0.11,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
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
            if let Some((buffer, count)) = &self.points {
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.set_vertex_buffer(0, buffer.slice(..));
                pass.draw(0..*count, 0..1);
            }
        }
        queue.submit([encoder.finish()]);
        queue.present(frame);
    }

    /// Camera frame (y down, z forward) to clip space for the current orbit: the eye starts at
    /// the camera's origin and turns about the cloud's centre.
    fn view_proj(&self) -> Mat4 {
        let (yaw, pitch, zoom) = self.orbit;
        let turn = Quat::from_rotation_y(yaw) * Quat::from_rotation_x(pitch);
        let back = turn * (-Vec3::Z * self.distance * zoom);
        let eye = self.centre + back;
        let up = turn * -Vec3::Y;
        let aspect = self.config.width as f32 / self.config.height.max(1) as f32;
        let near = (self.distance * zoom * 0.01).max(1e-3);
        // WebGPU's clip space: z in [0, 1], y up.
        perspective(FOV_Y, aspect, near, near * 1e4) * look_at_mat4(eye, self.centre, up)
    }
}

fn depth_view(device: &wgpu::Device, config: &wgpu::SurfaceConfiguration) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("dcirnet-web/depth"),
            size: wgpu::Extent3d {
                width: config.width,
                height: config.height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}
